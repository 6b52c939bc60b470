"""ArduCopter 4.5 in AUTO, modelled from ArduPilot's own source: pure numpy, no I/O.

``scurve`` is one straight leg as ``libraries/AP_Math/SCurve.cpp`` builds and flies it
(vectorised over many legs, plus a scalar twin with ``set_speed_max``); ``wpnav`` is the
jerk/snap and corner rules of ``libraries/AC_WPNav/AC_WPNav.cpp`` and the fly-through
blending of consecutive legs. SI units throughout (m, s); ArduPilot's cm and degrees are
converted only in ``wpnav.WPNavParams.from_ardupilot``.
"""
