"""The documentation site builds strictly, and its API pages cover every public name.

One ``mkdocs build --strict`` (module fixture) into a temporary folder: a broken link or
anchor, a page left out of the nav, a missing reference or a docstring that griffe cannot
parse fails it. No notebook is run here (``SMCJAX_DOCS_EXECUTE=false``):
tests/test_notebooks.py runs each one, and ``make docs`` shows the copies it keeps.
"""

import ast
import importlib
import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "smcjax"
# Each public module and its API page (site path).
API_PAGES = {
    "smcjax": "api/smcjax.html",
    "smcjax.plants": "api/plants.html",
    "smcjax.control": "api/control.html",
    "smcjax.sliding": "api/sliding.html",
    "smcjax.signals": "api/signals.html",
    "smcjax.estimators": "api/estimators.html",
    "smcjax.optim": "api/optim.html",
    "smcjax.bridge": "api/bridge.html",
}


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    out = tmp_path_factory.mktemp("site")
    completed = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(out)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={**os.environ, "SMCJAX_DOCS_EXECUTE": "false", "NO_MKDOCS_2_WARNING": "1"},
        timeout=600,
    )
    assert completed.returncode == 0, completed.stderr[-5000:]
    return out


def public_names(module: str) -> list:
    """The public names of a module by the project's convention: every redundant alias of
    its ``__init__.py`` (``from ._x import Foo as Foo``) and every name it defines without a
    leading underscore. Re-exported submodules (``from . import plants as plants``) are
    left out: each has its own page."""
    init = PACKAGE.joinpath(*module.split(".")[1:], "__init__.py")
    tree = ast.parse(init.read_text())
    names = []
    for node in ast.walk(tree):  # the TYPE_CHECKING block of smcjax's lazy exports too
        if isinstance(node, ast.ImportFrom) and node.module is not None:
            names += [a.name for a in node.names if a.asname == a.name]
    for node in tree.body:
        if isinstance(node, ast.Assign):
            names += [t.id for t in node.targets if isinstance(t, ast.Name)]
        elif isinstance(node, ast.FunctionDef | ast.ClassDef):
            names.append(node.name)
    return sorted({n for n in names if not n.startswith("_")})


@pytest.mark.parametrize("module", sorted(API_PAGES))
def test_every_public_name_is_on_its_api_page(site, module):
    names = public_names(module)
    assert names
    imported = importlib.import_module(module)
    for name in names:
        getattr(imported, name)  # the convention names what the module really exports
    page = (site / API_PAGES[module]).read_text()
    missing = [name for name in names if f'id="{module}.{name}"' not in page]
    assert not missing, f"not on {API_PAGES[module]}: {missing}"


def test_every_lazy_export_of_smcjax_is_public():
    # smcjax's names load lazily (PEP 562); the docs read the TYPE_CHECKING re-exports, so
    # a name added to _LAZY alone would be missing from the API page.
    import smcjax

    modules = {name for name in smcjax._LAZY if smcjax._LAZY[name] == f".{name}"}
    assert set(smcjax._LAZY) - modules <= set(public_names("smcjax"))


def test_every_notebook_has_a_page(site):
    for notebook in (ROOT / "notebooks").glob("*.ipynb"):
        assert (site / "notebooks" / f"{notebook.stem}.html").exists()


def test_equations_render_to_mathml(site):
    # $...$ in a page becomes MathML at build time (docs/_hooks.py): no JavaScript needed
    home = (site / "index.html").read_text()
    assert "<math" in home and "arithmatex" not in home


def test_pages_load_nothing_from_the_network(site):
    external = re.compile(r'<(?:script|link|img|iframe)\b[^>]*\b(?:src|href)="(?:https?:)?//')
    offenders = [
        str(path.relative_to(site))
        for path in site.rglob("*.html")
        if external.search(path.read_text(errors="replace"))
    ]
    assert not offenders


def test_no_sphinx_role_is_left_as_text(site):
    # :class:`X` in a docstring becomes a link or inline code (docs/_griffe.py)
    role = re.compile(r":(?:func|class|data|meth|attr|mod|obj|exc):<code>|:(?:func|class|meth):`")
    for page in API_PAGES.values():
        assert not role.search((site / page).read_text()), page


def test_links_to_repository_files_reach_the_sites_copy(site):
    # docs/getting-started.md links ../examples/van_der_pol_tracking.toml, as on the sources
    page = (site / "getting-started.html").read_text()
    assert 'href="examples/van_der_pol_tracking.toml"' in page
    copy = site / "examples" / "van_der_pol_tracking.toml"
    assert copy.read_text() == (ROOT / "examples" / "van_der_pol_tracking.toml").read_text()


def load_hooks():
    spec = importlib.util.spec_from_file_location("docs_hooks", ROOT / "docs" / "_hooks.py")
    hooks = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hooks)
    return hooks


def test_an_equation_number_is_set_beside_its_equation():
    hooks = load_hooks()
    numbered = hooks._display_mathml(r"y^{(r)} = F + G u \tag{3.4}")
    number = re.compile(r'<span class="equation-number"[^>]*>([^<]*)</span>')
    assert number.findall(numbered) == ["(3.4)"]
    equation = re.search(r"<math.*</math>", numbered).group(0)
    assert "3.4" not in equation and "<mtext>" not in equation
    several = hooks._display_mathml(r"e = y_d - y \tag*{(3.5), (3.8)}")
    assert number.findall(several) == ["(3.5), (3.8)"]
    assert "equation-number" not in hooks._display_mathml(r"u = (\ddot y^* - F)/G")


def test_names_are_one_identifier_and_named_operators_are_spaced_as_in_tex():
    hooks = load_hooks()
    mathml = hooks._mathml(
        r"(1 - \mathit{blend}) u_{\mathrm{raw}} + \operatorname{sw}(s) + \min {\lvert G\rvert}"
        r" + 10 \sin t",
        "inline",
    )
    assert '<mi style="font-style: italic">blend</mi>' in mathml
    assert "<mi>raw</mi>" in mathml and 'mathvariant="normal"' not in mathml
    # before its parenthesis no space; before anything else a thin one
    assert '<mo lspace="0.1667em" rspace="0">sw</mo>' in mathml
    assert '<mo lspace="0.1667em" rspace="0.1667em">min</mo>' in mathml
    assert '<mo lspace="0.1667em" rspace="0.1667em">sin</mo><mi>t</mi>' in mathml


def test_every_equation_of_the_derivations_renders(site):
    # docs/derivations.md is all equations: each one MathML, none left as $...$ or as a
    # LaTeX command latex2mathml did not know (it writes those out as <mi>\name</mi>)
    page = (site / "derivations.html").read_text()
    article = page[page.index("<article") : page.index("</article>")]
    assert article.count("<math") > 200 and "arithmatex" not in article
    assert not re.search(r"<m[io][^>]*>\\", article)
    prose = re.sub(r"<math.*?</math>|<code.*?</code>", "", article, flags=re.DOTALL)
    assert "$" not in re.sub(r"<[^>]+>", "", prose)
    numbers = re.findall(r'<span class="equation-number"[^>]*>([^<]*)</span>', article)
    assert numbers == ["(3.5), (3.8), (3.9)", "(3.4)", "(2.42)", "(2.44)"]
