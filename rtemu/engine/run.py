"""The run loop: one scenario, cycle by cycle, in emulated time, with its run directory.

:class:`Emulation` builds the computer (:mod:`rtemu.engine.system`), drives the event queue,
the medium and the nodes, watches deadlines, and writes the outputs as it goes. The engine's
own instrumentation (tracking error from the plant's exact state, bus statistics, the voltage
deadline check on delivered frames) observes; it never passes data between nodes.
"""

from __future__ import annotations

import gc
import itertools
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from rtemu.engine import system
from rtemu.engine.core import PRIO_SAMPLE, Environment
from rtemu.engine.frames import Codec, frame_bytes_of
from rtemu.engine.job import Job
from rtemu.engine.monitor import DeadlineMonitor, Miss
from rtemu.engine.nodes import ControllerNode, HostNode, PlantNode
from rtemu.engine.processor import Processor
from rtemu.errors import InputError, RunInterrupted
from rtemu.scenario import Scenario

#: A live run writes its logs out about this often (emulated ns), in the loop's idle time.
LIVE_FLUSH_NS = 10_000_000

_channels = itertools.count()


class Emulation:
    """One run of a scenario.

    Parameters
    ----------
    scenario : Scenario
        The validated scenario.
    out : Path, optional
        Run directory; nothing is written without one.
    progress : callable, optional
        ``progress(cycle, n_cycles)`` every ``progress_every`` cycles (also where the logs are
        flushed); may raise KeyboardInterrupt to stop the run cleanly.
    progress_every : int
        Cycles between progress calls.
    env : Environment, optional
        The event queue; pass a :class:`~rtemu.engine.rt.RealtimeEnvironment` for live pacing.
    placement : Placement, optional
        Which nodes run here (default all); the others are reached over ``real_bus``
        (:mod:`rtemu.engine.bridge`, design "Live runs").
    real_bus : can.BusABC, optional
        The real python-can bus of a live run with external nodes (the run shuts it down).
    bus_name : str
        How the real bus is named in the summary (``socketcan:vcan0``).
    outputs : rtemu.report.outputs.Outputs, optional
        Which of trace.json, frames.log and jobs.csv to write (default: the scenario's
        ``[outputs]``, all of them unless it says).
    """

    def __init__(self, scenario: Scenario, *, out: Path | None = None,
                 progress: Callable[[int, int], None] | None = None, progress_every: int = 100,
                 env: Environment | None = None, placement=None, real_bus=None,
                 bus_name: str | None = None, outputs=None) -> None:
        from rtemu.bus.medium import Medium, open_media
        from rtemu.engine.bridge import resolve_placement
        from rtemu.engine.work import _host_setpoints, _track_error
        from rtemu.plant import PlantSim
        from rtemu.report.rundir import RunDirectory

        s = self.scenario = scenario
        self.env = env if env is not None else Environment()
        self.placement = place = placement if placement is not None else resolve_placement(s)
        self.live = None  # the live link (rtemu.engine.live.LiveLink) of a run with a real bus
        if place.external and real_bus is None:
            raise InputError(f"nodes {', '.join(place.external)} are external: the run needs "
                             f"a real bus (--bus)")
        if real_bus is not None and not hasattr(self.env, "take_frames"):
            raise InputError("a run on a real bus needs live pacing (--live FACTOR)")
        self.period = s.period_ns
        self.deadline = s.deadline_ns
        self.n_cycles = s.n_cycles
        self.progress = progress
        self.progress_every = max(1, int(progress_every))
        self.codec = codec = Codec(s)
        self.out = Path(out) if out is not None else None
        names = [n.name for n in s.nodes if place.hosts(n.name)]
        from rtemu.report.outputs import Outputs

        self.outputs = outputs if outputs is not None else Outputs(**dict(s.outputs))
        self.rundir = RunDirectory(self.out, tracks=[*names, "bus"],
                                   outputs=self.outputs) if self.out else None
        if self.rundir is not None and "misses" in self.outputs.as_dict().values():
            from rtemu.report._gated import gate_outputs

            gate_outputs(self.rundir)
        self.monitor = DeadlineMonitor(self._on_miss, grace_ns=self.period,
                                       external=place.external)

        # --- plant --------------------------------------------------------------------
        robot = system.make_robot(s)
        # streamed in chunks (memory flat in the run's length); one cursor per reader
        self.reference = system.ReferenceStream(s)
        self._ref_track = self.reference.cursor()
        q0 = self.reference.rows(0, 1)[0].copy()
        self.sim = PlantSim(robot, q0, substep_ns=s.plant.substep_ns,
                            active_joints=s.plant.active_joints) if place.hosts("plant") else None

        # --- bus ----------------------------------------------------------------------
        channel = "rtemu0"
        taken = {m.channel for m in open_media()}
        while channel in taken:
            channel = f"rtemu{next(_channels) + 1}"
        self.medium = Medium(system.make_timing(s), channel=channel, seed=s.seed,
                             drop_prob=s.bus.drop_rate, error_prob=s.bus.bit_error_rate,
                             stats_window_ns=self.period)
        self.bus_stats = None
        try:
            self._build_nodes(s, robot, q0, codec, _host_setpoints)
            if hasattr(self.env, "take_frames"):  # paced: a live run
                from rtemu.engine.live import LiveLink

                self.live = LiveLink(self, real_bus, bus_name)
        except BaseException:
            self.medium.close()
            if real_bus is not None and self.live is None:
                real_bus.shutdown()
            raise
        if self.out is not None and self.outputs.frames != "none":
            gate = None
            if self.outputs.frames == "misses":
                from rtemu.report._gated import GatedJournal

                miss_window, period = self.rundir.gate, self.period
                gate = partial(GatedJournal, gate=miss_window, period_ns=period)
            self.medium.log_to(str(self.out / s.bus.log), gate=gate)
        if s.bus.mirror_interface is not None:
            self.medium.mirror_to(s.bus.mirror_interface, s.bus.mirror_channel)
        self._ready = self.medium.watch_ready()
        self._advance = self.medium.advance  # bound once: _advance_bus runs for every frame
        if self.rundir is not None and self.outputs.trace != "none":
            # every frame on the trace's bus track, straight from the medium
            self.rundir.trace.bus_names = dict(codec.names_by_id)
            self.medium.add_tap(self.rundir.trace.frame_tap)
        if self.plant is not None:
            self.plant.observers.append(self._on_voltage)

        # --- instrumentation ----------------------------------------------------------
        active = s.plant.active_joints
        self.err_sq = np.zeros(6)
        self.err_max = np.zeros(6)
        self._track_error = _track_error
        self.worst_chain = dict.fromkeys(active)
        self.cycles_done = 0
        # the misses output choice: the run directory hears of each cycle's start
        self._mark = self.rundir.cycle if self.rundir is not None and (
            self.rundir.gate is not None) else None
        self.worst_lateness: int | None = None
        self.wall_s = 0.0
        self.complete = False
        # how a run that did not finish ended (rtemu.engine.summary.run_state), and for the live
        # block why (interrupt, strict)
        self.interrupted = False
        self.failure: str | None = None
        self.stopped_by: str | None = None
        self._sample_cb = self._sample if self.live is None else self.live.sample
        # the logs go to disk every flush_every cycles: paced by the wall clock, in the loop's
        # idle time (the environment's idle hook; a flush of a progress step's frames took
        # 2.5-4 ms, two to four sampling periods of a live plant) and in smaller steps, each
        # overdue one at the next progress step at the latest
        self.flush_every = self.progress_every
        # the writers still to flush since the last flush_every step (the idle hook takes one
        # a call; a progress step flushes what is left)
        self._flush_steps: list[Callable[[], None]] = []
        set_idle = getattr(self.env, "set_idle", None)
        if set_idle is not None and self.rundir is not None:
            self.flush_every = max(1, min(self.progress_every, LIVE_FLUSH_NS // self.period))
            set_idle(self._idle)
        # tracking from the exact state where the plant and the reference (the host) both are;
        # with the plant external, from its encoder frames (LiveLink)
        self._track_here = self.plant is not None and self.host is not None

    # --- set-up -----------------------------------------------------------------------

    def _build_nodes(self, s: Scenario, robot, q0, codec: Codec, host_kernel) -> None:
        env, medium, place = self.env, self.medium, self.placement
        self.plant = None
        if place.hosts("plant"):
            ids = list(codec.volt_id.values())
            arm = "PLANT_ARM" in {m.name for m in codec.fc.db.messages}
            # controllers elsewhere see only the encoder frame's counter, and echo it
            volt_mod = codec.modulus[codec.encoder_message(s.plant.active_joints[0])] \
                if any(n.name in place.external for n in s.nodes) else None
            self.plant = PlantNode(
                medium.bus("plant", can_filters=system.filters(
                    ids + ([codec.frame_id("PLANT_ARM")] if arm else []))),
                self.sim, codec, period_ns=self.period, deadline_ns=self.deadline,
                policy=s.overrun, watchdog_cycles=s.plant.watchdog_cycles,
                volt_modulus=volt_mod)
        self.host = None
        self.processors: dict[str, Processor] = {}
        self.controllers: list[ControllerNode] = []
        self.structures: dict[int, str] = {}
        size = partial(frame_bytes_of, codec)
        for index, spec in enumerate(s.nodes):
            if not place.hosts(spec.name):
                continue
            model = system.processor_model(spec)
            proc = Processor(env, spec.name, model, monitor=self.monitor,
                             period_ns=self.period, n_cycles=self.n_cycles,
                             on_job=self._on_job)
            self.processors[spec.name] = proc
            work = None
            if spec.joints:
                work, structures = system.make_work(s, spec.joints, robot, q0)
                for j, st in zip(spec.joints, structures, strict=True):
                    self.structures[j] = str(st)
            remote = tuple(j for j in s.plant.active_joints if j not in spec.joints)
            charge = system.frame_charges(model, size, spec.joints, remote,
                                          codec.encoder_message)
            common = dict(joints=spec.joints, work=work, period_ns=self.period,
                          deadline_ns=self.deadline, policy=s.overrun, job_extra_ns=charge.job,
                          status_extra_ns=charge.status, monitor=self.monitor)
            if index == 0:
                cols = np.array([j - 1 for j in s.plant.active_joints], dtype=np.int64)
                cur = self.reference.cursor()

                def host_job(k, ops, cols=cols, cur=cur):
                    out = np.empty(len(cols))
                    i = k - cur.base
                    if 0 <= i < cur.size:  # the chunk held (cur.at inlined: no call)
                        host_kernel(i, cur.chunk, cols, out, ops)
                    else:
                        chunk, i = cur.at(k)
                        host_kernel(i, chunk, cols, out, ops)
                    return out

                bus = medium.bus(spec.name, can_filters=system.filters(
                    system.receive_ids(codec, s, spec.joints, host=True)))
                node = HostNode(spec.name, bus, proc, codec, host_job=host_job,
                                host_extra_ns=charge.sync + charge.setpoints,
                                setpoints_extra_ns=charge.setpoints,
                                all_joints=s.plant.active_joints, **common)
                self.host = node
            else:
                bus = medium.bus(spec.name, can_filters=system.filters(
                    system.receive_ids(codec, s, spec.joints, host=False)))
                node = ControllerNode(spec.name, bus, proc, codec, board=index, **common)
            self.controllers.append(node)
        # whom to wake when the medium put frames in a node bus's queue
        self._node_of = {node.bus: node for node in (self.plant, *self.controllers)
                         if node is not None}
        owner = {j: n.name for n in s.nodes for j in n.joints}
        # the voltages judged here: all where the plant is (arrival is measured there), else
        # those of the local nodes as they leave for the real bus
        self._expects = [(j, owner[j], f"j{j}") for j in s.plant.active_joints
                         if self.plant is not None or place.hosts(owner[j])]

    # --- the loop ---------------------------------------------------------------------

    def _sample(self) -> None:
        env = self.env
        t = env._now
        k = t // self.period
        self._advance_bus(t)
        if self._mark is not None:
            self._mark(k)
        self.monitor.sweep(t, self._backlogged)
        sim = self.sim
        # (a live plant that sampled this cycle late moves its deadline: PlantNode.excuse)
        deadline = t + self.deadline if self.plant is None else self.plant.deadline_of(k)
        if sim is not None and sim.braked:  # a braked joint expects nothing until re-armed
            self.monitor.expect_all(k, [e for e in self._expects if e[0] not in sim.braked], t,
                                    deadline)
        else:
            self.monitor.expect_all(k, self._expects, t, deadline)
        plant = self.plant
        if plant is not None:
            plant.sample(k, t)
            if self._track_here:
                cur = self._ref_track
                i = k - cur.base
                if 0 <= i < cur.size:  # the chunk held (cur.at inlined: no call)
                    self._track_error(cur.chunk, i, sim.state().q, self.err_sq, self.err_max)
                else:
                    chunk, i = cur.at(k)
                    self._track_error(chunk, i, sim.state().q, self.err_sq, self.err_max)
        if self.host is not None:
            self.host.release(k, t)
        self.cycles_done = k + 1
        if k + 1 < self.n_cycles:
            env.schedule(t + self.period, PRIO_SAMPLE, self._sample_cb)
        if (k + 1) % self.flush_every == 0 and self.rundir is not None:
            live = self.live
            self._flush_steps = [self.medium.flush, self.rundir.flush,
                                 *((live.flush,) if live is not None else ())]
        if (k + 1) % self.progress_every == 0:
            if self._flush_steps:
                # the logs on disk never lag more than a progress step (frames.log included)
                self.flush()
            if self.progress is not None:
                self.progress(k + 1, self.n_cycles)

    def flush(self) -> None:
        """Write what the logs hold to disk: frames.log, the run directory's files and a live
        run's plant trace."""
        self._flush_steps = []
        self.medium.flush()
        if self.rundir is not None:
            self.rundir.flush()
        if self.live is not None:
            self.live.flush()

    def _idle(self) -> None:
        # the paced loop has time to spare before its next event: one writer's flush (all
        # three at once took longer than a live plant's cycle has to spare)
        if self._flush_steps:
            self._flush_steps.pop()()

    def _advance_bus(self, t: int | None = None) -> None:
        # Deliver what completes up to t (default: now) and wake the nodes that got frames.
        # Called without t by env.run as the medium's event (medium.next_ns is due): once per
        # frame, so the clock is read here rather than in a wrapper.
        self._advance(self.env._now if t is None else t)
        ready = self._ready
        if ready:
            node_of = self._node_of
            # no copy of the list: a poll delivers nothing (only advance does), and a bus
            # appended during the loop would still be polled before the clear
            for bus in ready:
                node_of[bus].poll()
            ready.clear()

    # --- observers ----------------------------------------------------------------------

    def _on_voltage(self, t_ns: int, joint: int, cycle: int, volts: float, applied: bool) -> None:
        # The voltage frame as the plant received it (the plant decoded its cycle): check it
        # against its deadline. Frames lost on the bus never come here; the sweep finds them.
        self.monitor.frame_arrived(cycle, joint, t_ns)
        chain = t_ns - cycle * self.period
        worst = self.worst_chain[joint]
        if worst is None or chain > worst:
            self.worst_chain[joint] = chain

    def _on_job(self, node: str, job: Job) -> None:
        if self.medium.now_ns != job.finish_ns or self._ready:
            self._advance_bus(job.finish_ns)
        if self.rundir is not None:
            self.rundir.job_done(node, job.task, job.cycle, job.joint, job.release_ns,
                                 job.start_ns, job.finish_ns, job.ops, job.cost_ns)

    def _on_miss(self, miss: Miss) -> None:
        if miss.lateness_ns is not None and (self.worst_lateness is None
                                             or miss.lateness_ns > self.worst_lateness):
            self.worst_lateness = miss.lateness_ns
        if self.rundir is not None:
            self.rundir.miss(miss.as_dict())
            t = miss.finish_ns if miss.finish_ns is not None else miss.deadline_ns
            local = miss.node in self.processors  # an external node has no track here
            self.rundir.trace.instant(miss.node if miss.cause != "bus" and local else "bus",
                                      f"miss {miss.task} ({miss.cause})", t, miss.as_dict())

    # --- running ------------------------------------------------------------------------

    def run(self) -> dict[str, Any]:
        """Run to the end (or until interrupted); return the summary.

        Raises
        ------
        RunInterrupted
            On Ctrl-C (KeyboardInterrupt): the logs are flushed and closed and summary.json
            says ``complete: false``.
        """
        from rtemu.engine.rt import FellBehind

        wall0 = time.perf_counter()
        if self.rundir is not None:
            self.rundir.write_summary(self.summary())
        interrupted = False
        behind = None
        sync = getattr(self.env, "sync", None)
        try:
            if sync is not None:
                # live pacing. Everything set up so far lives for the whole run: frozen, the
                # collector no longer walks it (a full collection of the numba and cantools
                # objects stalled the loop 25-75 ms, behind the wall clock for 25 cycles)
                gc.collect()
                gc.freeze()
                sync()  # the wall-clock reference starts now, not at set-up
            if self.live is not None:
                self.live.start()  # an external plant: its cycle numbering, and arm it
            self.env.schedule(0, PRIO_SAMPLE, self._sample_cb)
            self.env.run(until=self.n_cycles * self.period, source=self.medium,
                         fire=self._advance_bus)
            self._advance_bus(self.env.now)
            self.monitor.finalize(self.n_cycles * self.period, self._worst_cost,
                                  self._backlogged)
            self.complete = True
        except KeyboardInterrupt:
            interrupted = self.interrupted = True
            self.stopped_by = "interrupt"
        except FellBehind as exc:
            # strict live mode: stopped cleanly (logs flushed) but with no verdict, since the
            # run no longer kept the wall clock its real-bus frames were timed by
            behind = exc
            self.stopped_by = "strict"
            self.failure = f"FellBehind: {exc}"
        except BaseException as exc:
            # a crash: summary.json says "failed" and carries no verdict
            self.failure = f"{type(exc).__name__}: {exc}"
            raise
        finally:
            self.wall_s = time.perf_counter() - wall0
            self.bus_stats = self.medium.stats()
            self.close()
            if self.failure is not None:
                self._write_failed_summary()
        summary = self.summary()
        if self.rundir is not None:
            self.rundir.write_summary(summary)
        if behind is not None:
            raise FellBehind(f"run of {self.scenario.name} stopped after {self.cycles_done} "
                             f"cycles: {behind}" + (f"; logs in {self.out}" if self.out else ""))
        if interrupted:
            raise RunInterrupted(
                f"run of {self.scenario.name} interrupted after {self.cycles_done} of "
                f"{self.n_cycles} cycles" + (f"; logs in {self.out}" if self.out else ""))
        return summary

    def _write_failed_summary(self) -> None:
        # best effort: the run's own exception is what propagates
        if self.rundir is not None:
            try:
                self.rundir.write_summary(self.summary())
            except Exception:  # the initial summary (no verdict) stays
                pass

    def _backlogged(self, node: str) -> bool:
        # still running or queuing earlier work at the sweep instant (a sampling instant,
        # when a processor that keeps up is idle); an external node's is not known here
        proc = self.processors.get(node)
        return proc is not None and proc.busy

    def _worst_cost(self, node: str, task: str) -> int | None:
        proc = self.processors.get(node)
        stats = None if proc is None else proc.stats.get(task)
        return None if stats is None else stats.worst_cost_ns

    def close(self) -> None:
        """Close the medium (logs, mirrors, node buses) and the run directory writers."""
        try:
            if not self.medium.closed:
                self.medium.close()
            if self.live is not None:
                self.live.close()
        finally:
            if self.rundir is not None:
                self.rundir.close()

    # --- the summary ----------------------------------------------------------------------

    def summary(self) -> dict[str, Any]:
        """The summary.json content (schema in the issue; more keys added)."""
        from rtemu.engine.summary import build_summary

        return build_summary(self)


def run_scenario(scenario: Scenario, **kwargs) -> dict[str, Any]:
    """Build and run an :class:`Emulation`; return its summary."""
    return Emulation(scenario, **kwargs).run()
