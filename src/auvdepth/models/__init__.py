"""Models: vehicles and their presets, the linear depth-plane model (Kadam & Tiwari eqs.
5-14), the depth transfer function (eqs. 15-17), the IPDT approximation (eq. 18), the
nonlinear model and its trim, parameter uncertainty, the controller, the paper's printed
values and conversions to and from python-control."""
