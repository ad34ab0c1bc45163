"""Griffe extensions of the smcjax site (mkdocs.yml, mkdocstrings ``extensions``).

Griffe reads the sources without importing them; two smcjax conventions need telling:

- **A re-export is public.** smcjax marks its public names the way diffrax and equinox do,
  by a redundant alias in the package's ``__init__.py`` (``from ._x import Foo as Foo``,
  PEP 484's explicit re-export), without ``__all__``. Griffe counts every imported name as
  private unless ``__all__`` lists it, so without this the API pages would show no member.
  Re-exported submodules (``from . import plants as plants``) stay off: each has its page.
- **Sphinx roles are links.** ``:class:`X``` in a docstring becomes a link to X's entry on
  the API pages where it has one, inline code where it has none.
- **An ``eqx.Module`` is a dataclass.** Its ``__init__`` takes its annotated fields, which
  its docstring documents under *Parameters*; griffe knows only ``@dataclass``, so it would
  see no such parameter and warn.
"""

import ast
import re

import griffe

API_SUBPACKAGES = ("plants", "control", "sliding", "signals", "optim", "bridge")
EQUINOX_MODULE = ("equinox.Module", "equinox._module.Module")
# Annotations of fields that are no parameter of __init__.
NOT_PARAMETERS = ("typing.ClassVar", "equinox.AbstractVar", "equinox.AbstractClassVar")


class RedundantAliasesArePublic(griffe.Extension):
    def on_alias_instance(self, *, node, alias, agent, **kwargs):
        if not isinstance(node, ast.ImportFrom) or node.module is None:
            return
        if any(name.name == name.asname == alias.name for name in node.names):
            alias.public = True


def _lineage(cls):
    """The class and the bases griffe resolves, base classes first."""
    try:
        return [*reversed(cls.mro()), cls]
    except ValueError:
        return [cls]


def _is_equinox_module(lineage) -> bool:
    return any(
        isinstance(base, griffe.Expr) and base.canonical_path in EQUINOX_MODULE
        for cls in lineage
        for base in cls.bases
    )


def _field_default(attribute):
    """The default of a field, ``eqx.field(default=...)`` read; None if it has none."""
    value = attribute.value
    if isinstance(value, griffe.ExprCall) and str(value.function).endswith("field"):
        for argument in value.arguments:
            if isinstance(argument, griffe.ExprKeyword) and argument.name == "default":
                return argument.value
            if isinstance(argument, griffe.ExprKeyword) and argument.name == "default_factory":
                return griffe.ExprCall(function=argument.value, arguments=[])
        return None
    return value


def _fields(cls):
    for member in cls.members.values():
        if member.is_alias or not member.is_attribute or member.annotation is None:
            continue
        # A ClassVar annotation leaves only the class-attribute label.
        labels = member.labels
        if "property" in labels or (
            "class-attribute" in labels and "instance-attribute" not in labels
        ):
            continue
        annotation = member.annotation
        path = getattr(annotation, "canonical_path", "")
        head = getattr(getattr(annotation, "left", None), "canonical_path", "")
        if path in NOT_PARAMETERS or head in NOT_PARAMETERS:
            continue
        yield griffe.Parameter(
            member.name,
            annotation=annotation,
            kind=griffe.ParameterKind.positional_or_keyword,
            default=_field_default(member),
            docstring=member.docstring,
        )


def _set_init(cls, processed):
    if cls.canonical_path in processed:
        return
    processed.add(cls.canonical_path)
    lineage = _lineage(cls)
    if _is_equinox_module(lineage) and not any("__init__" in c.members for c in lineage):
        parameters = {p.name: p for c in lineage for p in _fields(c)}
        self_ = griffe.Parameter("self", kind=griffe.ParameterKind.positional_or_keyword)
        init = griffe.Function(
            "__init__",
            lineno=0,
            endlineno=0,
            parent=cls,
            parameters=griffe.Parameters(self_, *parameters.values()),
            returns="None",
        )
        cls.set_member("__init__", init)


class EquinoxModulesAreDataclasses(griffe.Extension):
    def on_package(self, *, pkg, **kwargs):
        processed = set()
        stack = [pkg]
        while stack:
            obj = stack.pop()
            for member in obj.members.values():
                if member.is_alias:
                    continue
                if member.is_class:
                    _set_init(member, processed)
                if member.is_module or member.is_class:
                    stack.append(member)


# A Sphinx role in a docstring: :class:`~smcjax.optim.MPSO`, :meth:`SimProcess.advance_to`.
_ROLE = re.compile(r":(?:func|class|data|meth|attr|mod|obj|exc):`(~?)([\w.]+)`")
# The modules whose pages the site renders (mkdocs.yml's API reference).
API_MODULES = ("smcjax", *(f"smcjax.{m}" for m in API_SUBPACKAGES))


def _rendered(pkg):
    """``{path: path}`` of every object the API pages render, and ``{canonical: path}``."""
    public, canonical = {}, {}
    for module_path in API_MODULES:
        module = pkg if module_path == "smcjax" else pkg[module_path.removeprefix("smcjax.")]
        for name, member in module.members.items():
            if name.startswith("_") or not member.is_public or member.is_module:
                continue
            path = f"{module_path}.{name}"
            public[path] = path
            try:
                target = member.final_target if member.is_alias else member
            except griffe.AliasResolutionError:
                continue
            canonical.setdefault(target.path, path)
            if target.is_class:
                for sub in target.members:
                    if not sub.startswith("_"):
                        public[f"{path}.{sub}"] = f"{path}.{sub}"
                        canonical.setdefault(f"{target.path}.{sub}", f"{path}.{sub}")
    return public, canonical


def _scopes(obj):
    """Where a name in ``obj``'s docstring may be defined: its class, module, package, root."""
    scopes, parent = [], obj if obj.is_class else obj.parent
    while parent is not None:
        scopes.append(parent.path)
        parent = parent.parent
    return scopes


class SphinxRolesToReferences(griffe.Extension):
    """Sphinx roles (``:class:`X```) as links to the API pages, where X is on one of them,
    else as inline code: mkdocstrings reads Markdown, where a role would show as text."""

    def on_package(self, *, pkg, **kwargs):
        public, canonical = _rendered(pkg)

        def link(obj, match):
            short, name = match.groups()
            text = name.rsplit(".", 1)[-1] if short else name
            for scope in ["", *(f"{s}." for s in _scopes(obj))]:
                path = public.get(scope + name) or canonical.get(scope + name)
                if path:
                    return f"[`{text}`][{path}]"
            return f"`{text}`"

        stack = [pkg]
        while stack:
            obj = stack.pop()
            if obj.docstring is not None:
                obj.docstring.value = _ROLE.sub(lambda m, o=obj: link(o, m), obj.docstring.value)
            stack += [m for m in obj.members.values() if not m.is_alias]
