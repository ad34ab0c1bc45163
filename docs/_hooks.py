"""MkDocs hooks of the smcjax site (mkdocs.yml ``hooks:``).

- The notebooks (``notebooks/*.ipynb``) and the benchmark results (``benchmarks/README.md``
  and its figures) stay where they are in the repository; they join the site as
  ``notebooks/...`` and ``benchmarks/...``, one copy of each.
- Equations written as ``$...$`` or ``$$...$$`` (``pymdownx.arithmatex``) are converted to
  MathML at build time, which browsers draw without JavaScript, web fonts or network.
"""

import html
import re
from pathlib import Path

import latex2mathml.converter
from mkdocs.plugins import event_priority
from mkdocs.structure.files import File

ROOT = Path(__file__).resolve().parents[1]
# Repository files outside docs/ that the site shows, as globs relative to the repository.
EXTRA_FILES = ("notebooks/*.ipynb", "benchmarks/README.md", "benchmarks/results/*.png")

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


def _mathml(latex: str, display: str) -> str:
    return latex2mathml.converter.convert(html.unescape(latex.strip()), display=display)


def on_page_content(content, page, config, files):
    content = _DISPLAY.sub(lambda m: _mathml(m.group(1), "block"), content)
    return _INLINE.sub(lambda m: _mathml(m.group(1), "inline"), content)
