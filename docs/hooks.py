"""MkDocs hooks: the generated reports and the examples join the site beside the pages of docs/.

The pages link to them as `../reports/...` and `../examples/...`, which is where they are in the repository (so the
links work when the Markdown is read there too); in the site they sit at `reports/...` and `examples/...`, and the
links are rewritten to match. Links of those files back into the documentation (`../docs/config.md`) likewise.
"""

from __future__ import annotations

import re
from pathlib import Path

from mkdocs.structure.files import File, Files

ROOT = Path(__file__).resolve().parents[1]
SHARED = {"reports": ("*.md", "*.png", "*.json", "*.csv"), "examples": ("*.md", "*.toml")}
"""Repository folders whose files join the site, and which of their files."""


def on_files(files: Files, config) -> Files:  # noqa: ANN001 (MkDocsConfig)
    for folder, patterns in SHARED.items():
        for pattern in patterns:
            for path in sorted((ROOT / folder).rglob(pattern)):
                if any(part.startswith((".", "_")) or part.endswith("_out") for part in path.parts):
                    continue
                uri = path.relative_to(ROOT).as_posix()
                if files.get_file_from_path(uri) is None:
                    files.append(File.generated(config, uri, abs_src_path=str(path)))
    return files


_TO_SHARED = re.compile(r"\]\(\.\./(" + "|".join(SHARED) + r")/")
_TO_DOCS = re.compile(r"\]\((?:\.\./)+docs/")


def on_page_markdown(markdown: str, page, config, files) -> str:  # noqa: ANN001 (mkdocs' page, config, files)
    if page.file.src_uri.split("/")[0] in SHARED:
        depth = page.file.src_uri.count("/")
        return _TO_DOCS.sub("](" + "../" * depth, markdown)
    return _TO_SHARED.sub(r"](\1/", markdown)
