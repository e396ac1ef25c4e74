"""pyserial URL handlers for the lab (pyserial looks up ``protocol_<scheme>`` modules in the
packages listed in ``serial.protocol_handler_packages``, see
https://pyserial.readthedocs.io/en/latest/url_handlers.html).

* ``sim://<world>?seed=1&time_scale=5&robot=p3dx-sh`` - the emulator in-process (protocol_sim);
* ``faulty://<url>?drop=0.1&flip=0.01&seed=3`` - seeded line faults around any port
  (protocol_faulty), like pyserial's ``spy://`` wraps one to log it.

``register()`` adds this package to pyserial's list. The daemon calls it only when it is given
such a URL (bridge/link.py), so an onboard install never imports the lab.
"""

from __future__ import annotations

import serial

PACKAGE = "sim_firmware.urlhandler"


def register() -> None:
    if PACKAGE not in serial.protocol_handler_packages:
        serial.protocol_handler_packages.append(PACKAGE)
