"""Griffe extension of the docs build: read psmkit's Sphinx-flavoured docstrings.

psmkit's docstrings are numpy style with three Sphinx habits that
mkdocstrings does not understand on its own. At build time (the code is not
changed) this extension

- turns cross-reference roles (``:class:`WeightedQP```, ``:func:`~psmkit.train```,
  ``:meth:`fit```, ...) into links to the API reference when the target is
  rendered there, and into inline code otherwise, so no role is printed
  literally and no link dangles;
- gives a module or class attribute that has no docstring the ``#:`` comment
  lines right above it as its docstring;
- starts a "Notes" section at free text that follows a parameter list without
  a section header, which the numpy parser would otherwise read as more
  parameters;
- writes the ``name : meaning`` lines of a "Notation" section as a list
  (Markdown would run them together into one paragraph);
- drops the reStructuredText literal-block marker ``::`` (``text::`` reads
  ``text:``), since the indented block after it is already code in Markdown.

Options (``mkdocs.yml``): ``modules``, the modules whose pages exist in the
reference; only objects in them are linked.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

#: ``:role:`target``` with an optional ``~`` (show the last name only).
ROLE = re.compile(r":(?:py:)?(?:class|func|meth|attr|mod|data|exc|obj|const):`(~?)([^`]+)`")
#: Numpy sections whose items start with a name (a Returns item may be a bare type).
ITEM_SECTIONS = {"parameters", "other parameters", "attributes", "raises", "warns"}
#: A numpy item line: a name (or a comma-separated list), optionally `` : type``.
ITEM_LINE = re.compile(r"^\*{0,2}[A-Za-z_][\w.]*(\s*,\s*\*{0,2}[A-Za-z_][\w.]*)*\s*(:.*)?$")
UNDERLINE = re.compile(r"^-{3,}\s*$")


class SphinxCompat(griffe.Extension):
    """Rewrite docstrings of every loaded package once it is complete."""

    def __init__(self, modules: list[str] | None = None) -> None:
        self.modules = set(modules or ())

    def on_package(self, *, pkg: griffe.Module, loader: griffe.GriffeLoader, **kwargs: Any) -> None:
        # Runs again when a package is loaded again (mkdocstrings reloads a
        # preloaded package): the rewrite is idempotent.
        for obj in _walk(pkg):
            if obj.is_attribute and obj.docstring is None:
                _attach_comment_docstring(obj, loader)
            if obj.docstring is not None:
                text = _close_item_sections(obj.docstring.value)
                text = _drop_literal_markers(_notation_lists(text))
                obj.docstring.value = ROLE.sub(lambda match, obj=obj: self._role(obj, match), text)

    def _role(self, obj: griffe.Object, match: re.Match[str]) -> str:
        short, target = match.group(1) == "~", match.group(2).strip().lstrip(".")
        text = target.rsplit(".", 1)[-1] if short else target
        found = _resolve(obj, target)
        if found is not None and self._rendered(found):
            return f"[`{text}`][{found.path}]"
        return f"`{text}`"

    def _rendered(self, target: griffe.Object) -> bool:
        """Whether mkdocstrings renders ``target`` (so that a link to it resolves)."""
        if target.module.path not in self.modules:
            return False
        node: griffe.Object | None = target
        while node is not None and not node.is_module:
            if node.name.startswith("_") and not node.name.startswith("__"):
                return False
            if node is not target and node.is_function:
                return False
            if not node.docstring:  # undocumented members are not shown
                return False
            node = node.parent
        return True


if not hasattr(griffe.Extension, "on_package"):  # older griffe calls the hook by its old name
    SphinxCompat.on_package_loaded = lambda self, *, pkg, **kwargs: self.on_package(  # type: ignore[attr-defined]
        pkg=pkg, loader=kwargs.get("loader")
    )


def _walk(obj: griffe.Object):
    yield obj
    for member in list(obj.members.values()):
        if not member.is_alias:
            yield from _walk(member)


def _resolve(obj: griffe.Object, target: str) -> griffe.Object | None:
    """Find ``target`` as Sphinx would: in the object's scopes, then as an absolute path."""
    node: griffe.Object | None = obj
    while node is not None:
        if node.is_module or node.is_class:
            found = _lookup(node, target)
            if found is not None:
                return found
        node = node.parent
    head, _, rest = target.partition(".")
    try:
        root = obj.modules_collection[head]
    except KeyError:
        return None
    return _lookup(root, rest) if rest else root


def _lookup(scope: griffe.Object, dotted: str) -> griffe.Object | None:
    node: Any = scope
    for part in dotted.split("."):
        try:
            node = node.members[part]
            if node.is_alias:
                node = node.final_target
        except (KeyError, griffe.AliasResolutionError, griffe.CyclicAliasError):
            return None
    return node


def _attach_comment_docstring(attr: griffe.Object, loader: griffe.GriffeLoader | None) -> None:
    """``#: text`` lines right above an assignment become the attribute's docstring."""
    if attr.lineno is None or attr.filepath is None:
        return
    try:
        lines = attr.lines_collection[attr.filepath]
    except KeyError:
        return
    comment: list[str] = []
    index = attr.lineno - 2
    while index >= 0 and lines[index].strip().startswith("#:"):
        comment.insert(0, lines[index].strip()[2:].strip())
        index -= 1
    if comment:
        attr.docstring = griffe.Docstring(
            "\n".join(comment),
            lineno=index + 2,
            endlineno=attr.lineno - 1,
            parent=attr,
            parser=getattr(loader, "docstring_parser", None),
            parser_options=getattr(loader, "docstring_options", None),
        )


def _close_item_sections(text: str) -> str:
    """Put a "Notes" header before unindented prose that ends a numpy item section."""
    lines = text.split("\n")
    out: list[str] = []
    section = None
    for index, line in enumerate(lines):
        following = lines[index + 1] if index + 1 < len(lines) else ""
        if UNDERLINE.match(following) and line.strip():
            section = line.strip().lower()
        elif (
            section in ITEM_SECTIONS
            and line.strip()
            and not line.startswith((" ", "\t"))
            and not UNDERLINE.match(line)
            and index > 0
            and not lines[index - 1].strip()
            and not ITEM_LINE.match(line.strip())
        ):
            out.extend(["Notes", "-----"])
            section = "notes"
        out.append(line)
    return "\n".join(out)


def _drop_literal_markers(text: str) -> str:
    """``text::`` becomes ``text:``, ``text ::`` becomes ``text``, a lone ``::`` goes."""
    out = []
    for line in text.split("\n"):
        stripped = line.rstrip()
        if stripped.endswith("::") and not stripped.lstrip().startswith(">>>"):
            if stripped.strip() == "::":
                continue
            line = stripped[:-3] if stripped.endswith(" ::") else stripped[:-1]
        out.append(line)
    return "\n".join(out)


NOTATION_ITEM = re.compile(r"^(?P<names>[^:`]+?) : (?P<meaning>.*)$")


def _notation_lists(text: str) -> str:
    """``T : number of frames`` in a "Notation" section becomes ``- `T`: number of frames``."""
    lines = text.split("\n")
    out: list[str] = []
    section = None
    for index, line in enumerate(lines):
        following = lines[index + 1] if index + 1 < len(lines) else ""
        if UNDERLINE.match(following) and line.strip():
            section = line.strip().lower()
        elif section == "notation" and not line.startswith((" ", "\t")):
            match = NOTATION_ITEM.match(line)
            if match:
                line = f"- `{match['names'].strip()}`: {match['meaning']}"
        out.append(line)
    return "\n".join(out)
