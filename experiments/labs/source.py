"""The teacher and student versions of a lab, both from its one percent-format source.

A lab script marks each answer with a pair of lines, ``# BEGIN SOLUTION`` and
``# END SOLUTION`` (in code cells or in markdown cells). The student version replaces each
block by ``# YOUR CODE HERE`` and a placeholder derived from the block: in a code cell,
``NAME = lab.unanswered("NAME")`` for every name the block assigns at its own level (so the
check that uses the answer fails with :class:`experiments.labs.common.ExerciseNotAnswered`),
or ``return lab.unanswered("FUNCTION")`` when the block is the body of a function that
returns; in a markdown cell, ``*Your answer here.*``. The teacher version is the source with
the marker lines removed.
"""

from __future__ import annotations

import ast
import re
import textwrap
from dataclasses import dataclass

BEGIN, END = "# BEGIN SOLUTION", "# END SOLUTION"
YOUR_CODE = "# YOUR CODE HERE"
YOUR_ANSWER = "# *Your answer here.*"
_CELL = re.compile(r"^# %%(?P<rest>.*)$")
_DEF = re.compile(r"^(?P<indent>\s*)def\s+(?P<name>\w+)\s*\(")


@dataclass(frozen=True)
class SolutionBlock:
    """Lines ``start`` .. ``end`` (0-based, the marker lines included) of a source; ``body``:
    the lines between the markers; ``markdown``: the block is in a markdown cell;
    ``placeholder``: the lines the student version puts after ``# YOUR CODE HERE``."""

    start: int
    end: int
    indent: str
    body: tuple[str, ...]
    markdown: bool
    placeholder: tuple[str, ...]


def _assigned_names(tree: ast.Module) -> list[str]:
    names: list[str] = []

    def add(target):
        if isinstance(target, ast.Name):
            names.append(target.id)
        elif isinstance(target, (ast.Tuple, ast.List)):
            for t in target.elts:
                add(t)

    for node in tree.body:
        if isinstance(node, ast.Assign):
            for t in node.targets:
                add(t)
        elif isinstance(node, (ast.AnnAssign, ast.AugAssign)):
            add(node.target)
        elif isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            names.append(node.name)
    return list(dict.fromkeys(names))


def _returns(body: list[ast.stmt]) -> bool:
    """True if a ``return`` of these statements (at any depth, not in a nested function or
    class) leaves the enclosing function."""
    stack = list(body)
    while stack:
        node = stack.pop()
        if isinstance(node, ast.Return):
            return True
        if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef,
                                 ast.Lambda)):
            stack.extend(ast.iter_child_nodes(node))
    return False


def _placeholder(lines: list[str], where: str, body: list[str], start: int) -> list[str]:
    """The student's placeholder lines (without indentation) for a code block."""
    code = textwrap.dedent("\n".join(body))
    try:
        tree = ast.parse(code)
    except SyntaxError as exc:
        raise ValueError(f"{where}: the solution block at line {start + 1} is not valid Python "
                         f"on its own: {exc.msg} (line {exc.lineno} of the block)") from None
    if _returns(tree.body):
        indent = len(body[0]) - len(body[0].lstrip()) if body else 0
        for line in reversed(lines[:start]):
            m = _DEF.match(line)
            if m and len(m.group("indent")) < indent:
                return [f"return lab.unanswered({m.group('name')!r})"]
        raise ValueError(f"{where}: the solution block at line {start + 1} returns but is not "
                         "inside a function")
    names = _assigned_names(tree)
    if not names:
        raise ValueError(f"{where}: the solution block at line {start + 1} assigns no name and "
                         "returns nothing, so the student version has no placeholder; make "
                         "the block assign the answer (answer = ...)")
    return [f"{name} = lab.unanswered({name!r})" for name in names]


def solution_blocks(text: str, where: str = "lab") -> list[SolutionBlock]:
    """The solution blocks of a percent-format source, in order; ValueError (naming ``where``
    and the line) for unpaired or nested markers or a block without a placeholder."""
    lines = text.splitlines()
    blocks = []
    markdown = False
    start = None
    for i, line in enumerate(lines):
        m = _CELL.match(line)
        if m:
            if start is not None:
                raise ValueError(f"{where}: line {start + 1}: {BEGIN} has no {END} before the "
                                 "next cell")
            markdown = "[markdown]" in m.group("rest")
            continue
        stripped = line.strip()
        if stripped == BEGIN:
            if start is not None:
                raise ValueError(f"{where}: line {i + 1}: {BEGIN} inside another solution "
                                 f"block (opened at line {start + 1})")
            start = i
        elif stripped == END:
            if start is None:
                raise ValueError(f"{where}: line {i + 1}: {END} without {BEGIN}")
            body = lines[start + 1:i]
            indent = lines[start][:len(lines[start]) - len(lines[start].lstrip())]
            place = [] if markdown else _placeholder(lines, where, body, start)
            blocks.append(SolutionBlock(start, i, indent, tuple(body), markdown, tuple(place)))
            start = None
    if start is not None:
        raise ValueError(f"{where}: line {start + 1}: {BEGIN} has no {END}")
    return blocks


def teacher_text(text: str, where: str = "lab") -> str:
    """The teacher version: the source without its marker lines."""
    blocks = solution_blocks(text, where)
    drop = {b.start for b in blocks} | {b.end for b in blocks}
    lines = [line for i, line in enumerate(text.splitlines()) if i not in drop]
    return "\n".join(lines) + "\n"


def student_text(text: str, where: str = "lab") -> str:
    """The student version: every solution block replaced by ``# YOUR CODE HERE`` and its
    placeholder (code) or by ``*Your answer here.*`` (markdown)."""
    lines = text.splitlines()
    out: list[str] = []
    pos = 0
    for b in solution_blocks(text, where):
        out.extend(lines[pos:b.start])
        if b.markdown:
            out.append(b.indent + YOUR_ANSWER)
        else:
            out.append(b.indent + YOUR_CODE)
            out.extend(b.indent + p for p in b.placeholder)
        pos = b.end + 1
    out.extend(lines[pos:])
    return "\n".join(out) + "\n"


def to_notebook(text: str):
    """A percent-format script as an nbformat v4 notebook (no outputs), through jupytext."""
    import jupytext

    return jupytext.reads(text, fmt="py:percent")


def notebook_json(text: str) -> str:
    """A percent-format script as the JSON text of an .ipynb file."""
    import jupytext

    return jupytext.writes(to_notebook(text), fmt="ipynb")
