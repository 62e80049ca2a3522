"""Vendor the URDFs dlcc's tests and examples need from the `example-robot-data` PyPI package (131 MB, so CI does
not install it): copy TIAGo's and Panda's URDFs with their <visual> and <collision> elements removed (meshes are
never loaded), and the licence texts, into dlcc_sym/spatial/data/.

    python -m pip download --no-deps example-robot-data -d /tmp/erd
    python -m dlcc_sym.spatial.vendor /tmp/erd/example_robot_data-*.whl

Takes the wheel (or an unpacked `.../share/example-robot-data/robots` folder). Comments (the files' own notices) are
kept; nothing else changes.
"""

from __future__ import annotations

import argparse
import sys
import zipfile
from pathlib import Path

from lxml import etree

ROBOTS = "cmeel.prefix/share/example-robot-data/robots/"
FILES = {  # vendored name: path under robots/
    "tiago.urdf": "tiago_description/robots/tiago.urdf",
    "tiago_no_hand.urdf": "tiago_description/robots/tiago_no_hand.urdf",
    "panda.urdf": "panda_description/urdf/panda.urdf",
}
LICENCES = {
    "LICENSE.Apache-2.0": "panda_description/LICENSE",
    "README.tiago_description.md": "tiago_description/README.md",
    "README.panda_description.md": "panda_description/README.md",
}
OUT = Path(__file__).resolve().parent / "data"


def strip(data: bytes) -> bytes:
    """The URDF without its <visual> and <collision> elements."""
    root = etree.fromstring(data, etree.XMLParser(remove_blank_text=False))
    for tag in ("visual", "collision"):
        for element in root.findall(f"link/{tag}"):
            tail = element.getprevious()
            parent = element.getparent()
            if tail is not None and element.tail is not None:  # keep the indentation of what follows
                tail.tail = element.tail
            elif element.tail is not None:
                parent.text = (parent.text or "") if parent.text and parent.text.strip() else element.tail
            parent.remove(element)
    return etree.tostring(root.getroottree(), xml_declaration=True, encoding="utf-8") + b"\n"


def reader(source: Path):
    if source.is_file():
        wheel = zipfile.ZipFile(source)
        return lambda rel: wheel.read(ROBOTS + rel)
    return lambda rel: (source / rel).read_bytes()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("source", type=Path, help="example-robot-data wheel, or its robots/ folder")
    args = parser.parse_args(argv)
    read = reader(args.source)
    OUT.mkdir(parents=True, exist_ok=True)
    for name, rel in FILES.items():
        (OUT / name).write_bytes(strip(read(rel)))
    for name, rel in LICENCES.items():
        (OUT / name).write_bytes(read(rel))
    if args.source.is_file():
        with zipfile.ZipFile(args.source) as wheel:
            licence = next(n for n in wheel.namelist() if n.endswith(".dist-info/licenses/LICENSE"))
            (OUT / "LICENSE.example-robot-data").write_bytes(wheel.read(licence))
    print(f"wrote {len(FILES)} URDFs and their licences to {OUT}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
