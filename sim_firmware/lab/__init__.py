"""The lab: everything that exists to try the daemon and the navigator out, never needed on a
robot. The demo (emulator + daemon + the paper's goal), and the paper-replication tools.
The onboard packages (protocol, control, bridge) never import from here (tests/test_layering.py).
"""
