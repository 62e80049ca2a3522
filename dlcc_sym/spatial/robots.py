"""Robots by name: ``arm.urdf = "erd:ur5"`` resolves a URDF of the `example-robot-data` package (installed by
``pip install 'dlcc[robots]'``; `dlcc robots --list` shows them).

A name is a URDF file's stem under the package's ``robots/`` folder (``erd:panda``, ``erd:tiago_no_hand``,
``erd:ur5_robot``), ``NAME_robot`` may drop its suffix (``erd:ur5``), and a stem found in two packages is named with
its package (``erd:anymal_c_simple_description/anymal``). Meshes are never loaded.
"""

from __future__ import annotations

import difflib
from pathlib import Path

from ..errors import ConfigError

PREFIX = "erd:"
DISTRIBUTION = "example-robot-data"
INSTALL = "pip install 'dlcc[robots]' (the example-robot-data package)"


def robots_dir() -> Path | None:
    """The package's robots/ folder, or None where it is not installed."""
    import importlib.metadata as md

    try:
        dist = md.distribution(DISTRIBUTION)
    except md.PackageNotFoundError:
        return None
    for rel in ("cmeel.prefix/share/example-robot-data/robots", "share/example-robot-data/robots"):
        path = Path(str(dist.locate_file(rel)))
        if path.is_dir():
            return path
    for f in dist.files or ():
        text = str(f)
        if "example-robot-data/robots/" in text:
            return Path(str(dist.locate_file(text[:text.index("robots/") + len("robots")])))
    return None


def available(root: Path | None = None) -> dict[str, Path]:
    """Every name -> its URDF path (stems, and package/stem for a stem found in several packages)."""
    root = robots_dir() if root is None else root
    if root is None:
        return {}
    files = sorted(root.glob("*/*/*.urdf")) + sorted(root.glob("*/*.urdf"))
    by_stem: dict[str, list[Path]] = {}
    for f in files:
        by_stem.setdefault(f.stem, []).append(f)
    names: dict[str, Path] = {}
    for stem, paths in sorted(by_stem.items()):
        if len(paths) == 1:
            names[stem] = paths[0]
        else:
            for p in paths:
                names[f"{p.relative_to(root).parts[0]}/{stem}"] = p
    return names


def resolve(text: str, root: Path | None = None) -> Path:
    """The URDF path of ``erd:NAME``; a ConfigError naming the fix where the package is missing or the name
    unknown."""
    name = text[len(PREFIX):] if text.startswith(PREFIX) else text
    base = robots_dir() if root is None else root
    if base is None:
        raise ConfigError(f"arm.urdf: '{text}' names a robot of the {DISTRIBUTION} package, which is not installed; "
                          f"{INSTALL}, or give the URDF's path")
    names = available(base)
    if name in names:
        return names[name]
    if f"{name}_robot" in names:
        return names[f"{name}_robot"]
    several = [k for k in names if k.endswith(f"/{name}")]
    if several:
        raise ConfigError(f"arm.urdf: '{text}' is in several packages; name one: "
                          + ", ".join(f"erd:{k}" for k in several))
    close = difflib.get_close_matches(name, list(names), n=1, cutoff=0.6)
    hint = f"did you mean 'erd:{close[0]}'?" if close else "dlcc robots --list shows the names"
    raise ConfigError(f"arm.urdf: no robot '{name}' in {DISTRIBUTION}; {hint}")


def name_of(path: Path) -> str | None:
    """``erd:NAME`` for a URDF inside the installed package (results.json records it so), else None."""
    base = robots_dir()
    if base is None:
        return None
    path = Path(path).resolve()
    for name, p in available(base).items():
        if p.resolve() == path:
            return PREFIX + name
    return None


def listing(root: Path | None = None) -> str:
    """`dlcc robots --list`: the names, their moving joints and root link, or how to install the package."""
    from xml.etree import ElementTree

    base = robots_dir() if root is None else root
    if base is None:
        return f"no robots: the {DISTRIBUTION} package is not installed ({INSTALL})"
    rows = []
    for name, path in available(base).items():
        try:
            tree = ElementTree.parse(path).getroot()
        except ElementTree.ParseError:
            continue
        joints = [j for j in tree.iter("joint") if j.get("type") in ("revolute", "continuous", "prismatic")
                  and j.find("mimic") is None]
        children = {j.find("child").get("link") for j in tree.iter("joint") if j.find("child") is not None}
        roots = [link.get("name") for link in tree.iter("link") if link.get("name") not in children]
        rows.append(f"erd:{name:<40} {len(joints):>3} joints  root {roots[0] if roots else '-':<24} "
                    f"{path.relative_to(base)}")
    return (f"{len(rows)} robots of {DISTRIBUTION} ({base}); use as arm.urdf = \"erd:NAME\" with its base_link and "
            "tool_link:\n" + "\n".join(rows))
