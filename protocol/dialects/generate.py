"""Regenerate ``protocol/dialects/fwswarm.py`` from ``fwswarm.xml`` with pymavlink's own generator.

Run ``python -m protocol.dialects.generate`` after editing the XML; a test checks that the committed
module is what the generator produces from the committed XML. The XML includes ``ardupilotmega.xml``
(ArduPilot's dialect, which includes ``common.xml``); the generator is given pymavlink's copies of every
message definition it ships, so the dialect always matches the ardupilotmega and common definitions of the
installed pymavlink.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

__all__ = ["XML_PATH", "MODULE_PATH", "generate_source"]

XML_PATH = Path(__file__).with_name("fwswarm.xml")
MODULE_PATH = Path(__file__).with_name("fwswarm.py")


def generate_source(xml_path: Path = XML_PATH) -> str:
    """Run mavgen (Python, MAVLink 2) on ``xml_path`` and return the generated module's source."""
    import pymavlink
    from pymavlink.generator import mavgen

    defs = Path(pymavlink.__file__).parent / "dialects" / "v20"
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        for xml in defs.glob("*.xml"):  # ardupilotmega.xml and everything it includes
            shutil.copy(xml, d / xml.name)
        shutil.copy(xml_path, d / "fwswarm.xml")
        opts = mavgen.Opts(str(d / "fwswarm"), wire_protocol="2.0", language="Python3", validate=False)
        if not mavgen.mavgen(opts, [str(d / "fwswarm.xml")]):
            raise RuntimeError(f"mavgen failed on {xml_path}")
        return (d / "fwswarm.py").read_text()


def main() -> int:
    """Write the generated module next to the XML."""
    MODULE_PATH.write_text(generate_source())
    sys.stderr.write(f"wrote {MODULE_PATH}\n")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
