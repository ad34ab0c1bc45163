"""Griffe extensions of the smcjax site (mkdocs.yml, mkdocstrings ``extensions``).

Griffe reads the sources without importing them; two smcjax conventions need telling:

- **A re-export is public.** smcjax marks its public names the way diffrax and equinox do,
  by a redundant alias in the package's ``__init__.py`` (``from ._x import Foo as Foo``,
  PEP 484's explicit re-export), without ``__all__``. Griffe counts every imported name as
  private unless ``__all__`` lists it, so without this the API pages would show no member.
  Re-exported submodules (``from . import plants as plants``) stay off: each has its page.
- **An ``eqx.Module`` is a dataclass.** Its ``__init__`` takes its annotated fields, which
  its docstring documents under *Parameters*; griffe knows only ``@dataclass``, so it would
  see no such parameter and warn.
"""

import ast

import griffe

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
