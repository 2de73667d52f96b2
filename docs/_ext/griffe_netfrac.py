"""Griffe extension for the docs site: netfrac's docstrings, read as they are.

netfrac's docstrings are plain text with a few reStructuredText habits; the
site renders them as Markdown (mkdocstrings, ``docstring_style: numpy``)
without any change to ``src/``.  Two rewrites, on the text only:

1. Sphinx roles become code spans: ``:func:`~a.b.c``` -> ```c```,
   ``:class:`a.b``` -> ```a.b``` (Markdown has no roles; left alone they
   show as ``:func:`` before the name).
2. In a numpy section (``Parameters`` over a line of dashes), this project
   writes ``name : what it is`` with the description where numpy puts the
   type.  Such an item becomes ``name`` with the text indented below it, so
   the rendered table shows it as the description; a real type (``int``,
   ``float, optional``, ``Sequence[str]``) is kept as the type.  A paragraph
   after the items, at the items' indentation (e.g. "Raises ... when ..."),
   ends the section: it is moved under a ``Notes`` heading instead of being
   read as a parameter.
3. The same ``name : what it is`` lines in plain text (a dataclass's
   fields listed in its docstring, with no section title) become a
   Markdown list, one item per name, instead of one run-on paragraph.

Documented parameters are still checked against the signatures (griffe's
``warn_unknown_params``), so a docstring naming a parameter that no longer
exists fails ``mkdocs build --strict``.
"""

from __future__ import annotations

import re

import griffe

_ROLE = re.compile(r":(?:py:)?(?:func|class|meth|mod|attr|data|obj|exc|const|ref|term):`([^`]+)`")
_SECTION = {"parameters", "other parameters", "returns", "yields", "receives", "raises", "warns", "attributes"}
_PLAIN_ITEM = re.compile(r"([A-Za-z_][\w, ]*?) : (\S.*)")
_TYPE = re.compile(r"[\w.\[\]|, ]+")


def _role(match: re.Match) -> str:
    target = match.group(1).strip()
    m = re.fullmatch(r"(.*?)\s*<(.+)>", target)
    if m:  # :func:`text <target>`
        return f"`{m.group(1)}`"
    if target.startswith("~"):
        target = target[1:].rsplit(".", 1)[-1]
    return f"`{target}`"


def _looks_like_type(text: str) -> bool:
    text = text.strip()
    if not text or not _TYPE.fullmatch(text):
        return False
    return " " not in text or text.endswith(", optional") or "[" in text or "|" in text


def rewrite(text: str) -> str:
    """The docstring text with roles as code spans and numpy items mended."""
    text = _ROLE.sub(_role, text)
    lines = text.split("\n")
    out: list[str] = []
    i = 0
    in_section = False
    base = 0
    blank_before = True
    in_list = False
    while i < len(lines):
        line = lines[i]
        nxt = lines[i + 1] if i + 1 < len(lines) else ""
        stripped = line.strip()
        if stripped.lower() in _SECTION and re.fullmatch(r"\s*-{3,}\s*", nxt):
            in_section, base = True, len(line) - len(line.lstrip())
            out += [line, nxt]
            i += 2
            blank_before = False
            continue
        if in_section and stripped:
            indent = len(line) - len(line.lstrip())
            if indent == base and re.fullmatch(r"\s*-{3,}\s*", nxt):
                in_section = False  # the next section's title
            elif indent == base:
                name, sep, rest = stripped.partition(" : ")
                if not sep and stripped.endswith(" :"):
                    name, sep, rest = stripped[:-2], " :", ""
                if sep and re.fullmatch(r"\*{0,2}[\w., ]+", name) and not _looks_like_type(rest):
                    out.append(" " * base + name)
                    if rest:
                        out.append(" " * (base + 4) + rest)
                    i += 1
                    blank_before = False
                    continue
                if not sep and blank_before:
                    # a closing paragraph, not an item
                    in_section = False
                    out += [" " * base + "Notes", " " * base + "-----"]
        if not in_section and stripped:
            indent = len(line) - len(line.lstrip())
            item = _PLAIN_ITEM.fullmatch(line)
            if item and (blank_before or in_list):
                out.append(f"- `{item.group(1)}`: {item.group(2)}")
                in_list = True
                blank_before = False
                i += 1
                continue
            if in_list and indent == 0:
                in_list = False
                if not blank_before:
                    out.append("")
        elif not stripped:
            in_list = in_list and _continues_list(lines, i)
        blank_before = not stripped
        out.append(line)
        i += 1
    return "\n".join(out)


def _continues_list(lines: list[str], i: int) -> bool:
    """Whether the list goes on after the blank line ``i``."""
    for line in lines[i + 1:]:
        if line.strip():
            return bool(_PLAIN_ITEM.fullmatch(line)) or line.startswith(" ")
    return False


class NetfracDocstrings(griffe.Extension):
    """Rewrite each docstring once the package is loaded."""

    def on_object(self, *, obj: griffe.Object, **kwargs) -> None:
        if obj.is_alias or obj.docstring is None:
            return
        obj.docstring.value = rewrite(obj.docstring.value)
