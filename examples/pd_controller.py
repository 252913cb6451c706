"""A PD position controller for `rtemu plant`, in python-can and cantools only (no rtemu import).

On every encoder frame (ENC_A, counter k mod 16) it computes u_j = kp_j (ref_j - c_j) - kd_j c'_j
in encoder counts for joints 1-3 and answers with VOLT_J1..3, echoing k in the cycle field. It
holds the pose it finds, or moves joint 1 by --move rad. Once it has answered 100 frames (it
runs in time by then) it sends PLANT_ARM: the plant's watchdog braked the arm meanwhile. When
the plant says it is braked after that (PLANT_SAFETY: answers came late), it re-arms 100
answers later.
    python examples/pd_controller.py --bus socketcan:vcan0 --duration 10 --move 0.05
"""
import argparse
import sys
import time
from pathlib import Path

import can
import cantools

# volts per encoder count and per count/s: the PD gains rtemu places (3 Hz, damping 0.8) for
# the PUMA 560 at its home pose; +V moves the counts up on every joint
KP = {1: 0.0231, 2: 0.0110, 3: 0.0080}
KD = {1: 0.00196, 2: 0.00093, 3: 0.00068}
PERIOD_S = 0.001


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bus", default="socketcan:vcan0", help="INTERFACE:CHANNEL")
    ap.add_argument("--dbc", default=str(Path(__file__).parents[1] / "scenarios" / "rtemu.dbc"))
    ap.add_argument("--duration", type=float, default=10.0, help="seconds")
    ap.add_argument("--move", type=float, default=0.0, help="move joint 1 by this many rad")
    args = ap.parse_args()
    db = cantools.database.load_file(args.dbc)
    enc, arm, safety = (db.get_message_by_name(n) for n in ("ENC_A", "PLANT_ARM", "PLANT_SAFETY"))
    volt = {j: db.get_message_by_name(f"VOLT_J{j}") for j in KP}
    interface, _, channel = args.bus.partition(":")
    bus = can.Bus(interface=interface, channel=channel,
                  can_filters=[{"can_id": m.frame_id, "can_mask": 0x7FF, "extended": False}
                               for m in (enc, safety)])
    cpr1 = -9964.866  # counts per rad of joint 1 (signed: the encoder is on the motor)
    ref, last, sent, arm_at = {}, {}, 0, 300
    try:
        t0 = time.monotonic()
        while time.monotonic() - t0 < args.duration:
            msg = bus.recv(0.1)
            if msg is None:
                continue
            sig = db.decode_message(msg.arbitration_id, msg.data, decode_choices=False)
            if msg.arbitration_id == safety.frame_id:
                if sig["braked"] and arm_at < sent:  # braked after our arm: again, later
                    arm_at = sent + 300
                continue
            if sent == arm_at:  # 100 frames answered: arm the plant
                bus.send(can.Message(arbitration_id=arm.frame_id, is_extended_id=False,
                                     data=arm.encode({"joints": 0b111})))
            for j in KP:
                c = sig[f"enc_{j}"]
                if j not in ref:
                    ref[j] = c
                target = ref[j] + (args.move * cpr1 if j == 1 and time.monotonic() - t0 > 0.5
                                   else 0.0)
                rate = (c - last.get(j, c)) / PERIOD_S
                last[j] = c
                u = max(-9.99, min(9.99, KP[j] * (target - c) - KD[j] * rate))
                bus.send(can.Message(arbitration_id=volt[j].frame_id, is_extended_id=False,
                                     data=volt[j].encode({"dac": u, "cycle": sig["cycle"]})))
                sent += 1
    except KeyboardInterrupt:
        pass
    finally:
        bus.shutdown()
    if not sent:
        print(f"pd_controller: error: no encoder frame from a plant on {args.bus} in "
              f"{args.duration:g} s (is `rtemu plant --bus {args.bus}` running?)", file=sys.stderr)
        return 1
    print(f"pd_controller: {sent} voltage frames sent; joint counts {last}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
