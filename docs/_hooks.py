"""MkDocs hooks of the smcjax site (mkdocs.yml ``hooks:``).

- The notebooks (``notebooks/*.ipynb``), the benchmark results (``benchmarks/README.md``
  and its figures) and the example scenarios stay where they are in the repository; they
  join the site as ``notebooks/...``, ``benchmarks/...`` and ``examples/...``, one copy of
  each. A page's link to them is written as in the repository (``../examples/x.toml`` from
  ``docs/``, which works when reading the sources too) and pointed at the site's copy.
- Equations written as ``$...$`` or ``$$...$$`` (``pymdownx.arithmatex``) are converted to
  MathML at build time, which browsers draw without JavaScript, web fonts or network.
"""

import html
import posixpath
import re
from pathlib import Path

import latex2mathml.converter
from mkdocs.plugins import event_priority
from mkdocs.structure.files import File

ROOT = Path(__file__).resolve().parents[1]
# Repository files outside docs/ that the site shows, as globs relative to the repository.
EXTRA_FILES = (
    "notebooks/*.ipynb",
    "benchmarks/README.md",
    "benchmarks/results/*.png",
    "examples/*.toml",
)
# A Markdown link or image target, relative: ](target) or ](target#anchor).
_LINK = re.compile(r"\]\((?![a-z]+:|#|/)([^)\s#]+)")

# pymdownx.arithmatex (generic mode) wraps inline maths in \( \) and display maths in \[ \].
_INLINE = re.compile(r'<span class="arithmatex">\\\((.*?)\\\)</span>', re.DOTALL)
_DISPLAY = re.compile(r'<div class="arithmatex">\\\[(.*?)\\\]</div>', re.DOTALL)


@event_priority(100)  # before mkdocs-jupyter's on_files, which claims the .ipynb files
def on_files(files, config):
    for pattern in EXTRA_FILES:
        for path in sorted(ROOT.glob(pattern)):
            files.append(
                File(
                    path.relative_to(ROOT).as_posix(),
                    src_dir=str(ROOT),
                    dest_dir=config["site_dir"],
                    use_directory_urls=config["use_directory_urls"],
                )
            )
    return files


def on_page_markdown(markdown, page, config, files):
    """Links from docs/ to the repository's files that the site also holds, retargeted."""
    page_dir = Path(page.file.abs_src_path).parent

    def retarget(match):
        target = match.group(1)
        real = (page_dir / target).resolve()
        if not real.is_relative_to(ROOT) or real.is_relative_to(ROOT / "docs"):
            return match.group(0)
        uri = real.relative_to(ROOT).as_posix()
        if files.get_file_from_path(uri) is None:
            return match.group(0)
        site_dir = posixpath.dirname(page.file.src_uri) or "."
        return "](" + posixpath.relpath(uri, site_dir)

    return _LINK.sub(retarget, markdown)


def _mathml(latex: str, display: str) -> str:
    return latex2mathml.converter.convert(html.unescape(latex.strip()), display=display)


def on_page_content(content, page, config, files):
    content = _DISPLAY.sub(lambda m: _mathml(m.group(1), "block"), content)
    return _INLINE.sub(lambda m: _mathml(m.group(1), "inline"), content)
