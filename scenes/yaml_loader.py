"""The one YAML loader of the project (scene files, sweep and point files, benchmark
tolerances): PyYAML's safe loader that refuses duplicate keys, alias bombs (aliases that repeat
more than MAX_ALIAS_NODES nodes), nesting too deep to parse and absurd values, each as one
:class:`YamlError` line naming the source."""

from __future__ import annotations

import yaml

__all__ = ["MAX_ALIAS_NODES", "YamlError", "parse_yaml"]


class YamlError(ValueError):
    """A YAML text that cannot be read: one line naming its source, where and why."""


#: Nodes that YAML aliases may repeat in one file (each use of an anchor counts the
#: nodes it stands for); more is refused before anything is built, as an alias bomb.
MAX_ALIAS_NODES = 100_000


class _UniqueKeyLoader(yaml.SafeLoader):
    """yaml.SafeLoader (what yaml.safe_load uses) that rejects duplicate mapping keys."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if isinstance(key, str):
                if key in seen:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"duplicate key {key!r}", key_node.start_mark)
                seen.add(key)
        return super().construct_mapping(node, deep=deep)


def _count_text(n: int) -> str:
    return str(n) if n < 10**12 else f"about 10^{len(str(n)) - 1}"


def _check_aliases(root: yaml.Node, source: str) -> None:
    """Refuse (YamlError) a composed document whose aliases repeat more than
    MAX_ALIAS_NODES nodes in all, or refer to a node that contains them.

    An alias is the very node its anchor names, so the document is a graph; this counts the
    nodes of the tree it expands to (one pass over the distinct nodes, nothing expanded).
    """
    size: dict[int, int] = {}
    uses: dict[int, int] = {}
    nodes: dict[int, yaml.Node] = {}
    stack = [(root, False)]
    while stack:  # iterative post-order: children's sizes before their parent's
        node, done = stack.pop()
        key = id(node)
        if done:
            size[key] = 1 + sum(size[id(c)] for c in _children(node))
            continue
        uses[key] = uses.get(key, 0) + 1
        if key in size:
            continue
        if key in nodes:  # seen, size not known yet: it is its own ancestor
            mark = node.start_mark
            raise YamlError(f"{source}: the YAML anchor at line {mark.line + 1}, column "
                                 f"{mark.column + 1} is used inside itself (a recursive "
                                 "value); expected YAML without recursive aliases")
        nodes[key] = node
        stack.append((node, True))
        stack.extend((c, False) for c in reversed(_children(node)))
    extra = size[id(root)] - len(size)
    if extra > MAX_ALIAS_NODES:
        worst = max((k for k in size if uses[k] > 1), key=lambda k: size[k] * (uses[k] - 1))
        mark = nodes[worst].start_mark
        raise YamlError(
            f"{source}: YAML aliases repeat {_count_text(extra)} nodes (the anchor at line "
            f"{mark.line + 1}, column {mark.column + 1} alone {_count_text(size[worst])}), more "
            f"than the {MAX_ALIAS_NODES} allowed (an alias bomb?); expected the repeated values "
            "written out or fewer nested aliases")


def _children(node: yaml.Node) -> list:
    if isinstance(node, yaml.SequenceNode):
        return node.value
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    return []


def parse_yaml(text: str, source: str):
    """Parse YAML text with the safe loader; YamlError (one line) on a syntax error, on
    nesting too deep to parse, and on aliases that repeat more than MAX_ALIAS_NODES nodes."""
    loader = _UniqueKeyLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _check_aliases(node, source)
        return loader.construct_document(node)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise YamlError(" ".join(
            f"{source}: invalid YAML{where}: {problem}; expected valid YAML".split())
        ) from None
    except RecursionError:
        raise YamlError(f"{source}: YAML nested too deeply to parse; expected a file "
                        "nested a few levels deep") from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        if isinstance(exc, YamlError):
            raise
        first = (str(exc).splitlines() or [""])[0][:120]
        raise YamlError(f"{source}: invalid YAML value: {first}; expected numbers and "
                             "strings of ordinary size") from None
    finally:
        loader.dispose()
