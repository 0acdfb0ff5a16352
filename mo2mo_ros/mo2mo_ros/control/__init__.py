"""The control room: the bilateral law and the loop owner around it, ROS-free.

- law.py: the law, `BilateralController` (4-channel acceleration control, DOB and RFOB; the
  formulas in its docstring, units on `ControllerConfig`'s fields) and `Saturation`;
- loop.py: the loop owner, `ControlLoop` (modes, lockstep period matching, hold, watchdog, replay,
  the e-stop's `EStopLatch`) answering through `Outputs`;
- compiled.py, _periods.c: the same periods compiled (C), held equal to law.py and loop.py;
- headless.py: whole trials recorded on the compiled periods, without a graph.

The seam: a `ControlLoop` around a `BilateralController` is driven per period with the robots'
readings (`update(t_ns, {role: position}, now)` or `receive(role, t_ns, position, now)`, positions
[m], stamps [ns]) and answers forces [N] per role; the robots themselves are robots/'s `Robot`s
(control/ stands on robots/, never the reverse). The nodes (nodes/bilateral_controller.py,
nodes/robot_loop.py) only carry its inputs and outputs over ROS.

    from mo2mo_ros.control import BilateralController, ControllerConfig, ControlLoop, Outputs
    loop = ControlLoop(BilateralController(ControllerConfig()), outputs=Outputs())
"""
from mo2mo_ros.control.law import BilateralController, ControllerConfig, Saturation
from mo2mo_ros.control.loop import BILATERAL, IDLE, MODES, MOTION_COPY, ControlLoop, EStopLatch, Outputs

__all__ = ['BILATERAL', 'IDLE', 'MODES', 'MOTION_COPY', 'BilateralController', 'ControlLoop',
           'ControllerConfig', 'EStopLatch', 'Outputs', 'Saturation']
