"""MkDocs hooks of the smcjax site (mkdocs.yml ``hooks:``).

- The notebooks (``notebooks/*.ipynb``) join the site executed, from the copies that
  tests/test_notebooks.py keeps (docs/_notebooks.py); one whose copy is missing or stale is
  run here first, once for the tests and the site alike. ``SMCJAX_DOCS_EXECUTE=false`` (the
  docs test) runs none: those join the site as stored, without outputs.
- The benchmark results (``benchmarks/README.md`` and its figures) and the example
  scenarios stay where they are in the repository; they join the site as ``benchmarks/...``
  and ``examples/...``, one copy of each. A page's link to them is written as in the
  repository (``../examples/x.toml`` from ``docs/``, which works when reading the sources
  too) and pointed at the site's copy.
- Equations written as ``$...$`` or ``$$...$$`` (``pymdownx.arithmatex``) are converted to
  MathML at build time, which browsers draw without JavaScript, web fonts or network. A
  display equation's ``\\tag{...}`` is its number at the right margin.
"""

import html
import importlib.util
import os
import posixpath
import re
from pathlib import Path

import latex2mathml.converter
from mkdocs.plugins import event_priority
from mkdocs.structure.files import File

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("_notebooks", ROOT / "docs" / "_notebooks.py")
_notebooks = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_notebooks)
# Repository files outside docs/ that the site shows, as globs relative to the repository.
EXTRA_FILES = (
    "benchmarks/README.md",
    "benchmarks/results/*.png",
    "examples/*.toml",
)
# A Markdown link or image target, relative: ](target) or ](target#anchor).
_LINK = re.compile(r"\]\((?![a-z]+:|#|/)([^)\s#]+)")

# pymdownx.arithmatex (generic mode) wraps inline maths in \( \) and display maths in \[ \].
_INLINE = re.compile(r'<span class="arithmatex">\\\((.*?)\\\)</span>', re.DOTALL)
_DISPLAY = re.compile(r'<div class="arithmatex">\\\[(.*?)\\\]</div>', re.DOTALL)


def _notebook_source(name: str) -> Path:
    """The folder that ``notebooks/NAME.ipynb`` of the site is read from."""
    if _notebooks.fresh_copy(name) is None:
        if os.environ.get("SMCJAX_DOCS_EXECUTE", "true").lower() == "false":
            return ROOT
        _notebooks.execute(name)
    return _notebooks.EXECUTED


@event_priority(100)  # before mkdocs-jupyter's on_files, which claims the .ipynb files
def on_files(files, config):
    sources = [(ROOT, path) for pattern in EXTRA_FILES for path in sorted(ROOT.glob(pattern))]
    for path in sorted(_notebooks.NOTEBOOKS.glob("*.ipynb")):
        source = _notebook_source(path.stem)
        sources.append((source, source / path.relative_to(ROOT)))
    for src_dir, path in sources:
        files.append(
            File(
                path.relative_to(src_dir).as_posix(),
                src_dir=str(src_dir),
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


# An equation number, \tag{3.16} (shown as "(3.16)") or \tag*{(3.5), (3.8)} (shown as written).
_TAG = re.compile(r"\\tag(\*?)\{([^{}]*)\}")


# A named operator or function (\operatorname{sw}, \max, \sin): latex2mathml writes <mo>sw</mo>,
# which a browser spaces like a relation, "ε sw (s)", or <mi>sin</mi>, set against its
# argument, "sint". TeX's spacing instead: a thin space before the name, none between it and
# its parenthesis (a thin one before anything else).
_NAMED_OPERATOR = re.compile(
    r"<(mo|mi)>([A-Za-z]{2,})</\1>(?=(<mo[^>]*>(?:[(\[]|&#x00028;|&#x0005B;)</mo>)?)"
)


def _operator_spacing(match: re.Match) -> str:
    after = "0" if match[3] else "0.1667em"
    return f'<mo lspace="0.1667em" rspace="{after}">{match[2]}</mo>'


# A name of several letters (\mathrm{raw}, \mathit{blend}): latex2mathml writes one <mi> a
# letter, which a browser sets apart like a product of variables, "b l e n d". One <mi>.
_LETTERS = re.compile(r'<mrow>((?:<mi mathvariant="(?:normal|italic)">[A-Za-z]</mi>){2,})</mrow>')
_LETTER = re.compile(r'<mi mathvariant="(normal|italic)">([A-Za-z])</mi>')


def _one_identifier(match: re.Match) -> str:
    letters = _LETTER.findall(match[1])
    if len({variant for variant, _ in letters}) > 1:
        return match[0]
    name = "".join(letter for _, letter in letters)
    # A multi-letter <mi> is upright by default (MathML Core); \mathit asks for italic.
    style = ' style="font-style: italic"' if letters[0][0] == "italic" else ""
    return f"<mi{style}>{name}</mi>"


def _mathml(latex: str, display: str) -> str:
    mathml = latex2mathml.converter.convert(html.unescape(latex.strip()), display=display)
    mathml = _NAMED_OPERATOR.sub(_operator_spacing, mathml)  # before the names join
    return _LETTERS.sub(_one_identifier, mathml)


def _display_mathml(latex: str) -> str:
    """A display equation; its \\tag, which latex2mathml would glue to the end of the
    equation as text, is set at the right margin beside it, as in print (and as GitHub's
    MathJax draws the same source)."""
    tag = _TAG.search(latex)
    if tag is None:
        return _mathml(latex, "block")
    number = html.unescape(tag[2]) if tag[1] else f"({html.unescape(tag[2])})"
    equation = _mathml(_TAG.sub("", latex, count=1), "block")
    return (
        '<div class="equation" style="display: flex; align-items: center">'
        f'<div style="flex: 1; min-width: 0; overflow-x: auto">{equation}</div>'
        '<span class="equation-number" style="flex: none; margin-left: 1em">'
        f"{html.escape(number)}</span></div>"
    )


def on_page_content(content, page, config, files):
    content = _DISPLAY.sub(lambda m: _display_mathml(m.group(1)), content)
    return _INLINE.sub(lambda m: _mathml(m.group(1), "inline"), content)
