"""Control laws run by the emulated boards (import the law's module, e.g. ``rtemu.control.pd``)."""
