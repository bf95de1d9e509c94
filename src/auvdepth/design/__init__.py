"""Design: PD/PID tuning rules (Kadam & Tiwari eqs. 20-21 and published rules), the exact
gain-margin design, and the disturbance observer."""
