"""Real-hardware backends: what a real robot's 1 kHz loop reads and drives.

- :mod:`handoverkit.hardware.ft`: external wrist force/torque sensors behind
  one small :class:`~handoverkit.hardware.ft.WrenchSource` protocol; first the
  ATI Net F/T box over its RDT UDP stream, with a loopback double
  (:class:`~handoverkit.hardware.ft.FakeNetFT`) for tests and for developing
  without a box.

Nothing here imports MuJoCo, ``handoverkit.sim`` or a robot vendor's bindings
at package import; each backend module imports only what it needs.
"""
