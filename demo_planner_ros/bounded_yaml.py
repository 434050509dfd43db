"""YAML from users (task files, request arguments, start-up parameters), parsed within bounds.

libyaml's parser keeps its nesting on a heap stack, but the composer that turns its events into
Python objects recurses once per level: a 60 KB document nested 30 000 deep (`[[[...]]]`, or
`- - - ... x`) overflows the C stack and kills the process with SIGSEGV, before any Python
exception could be raised. So the events are walked first (no recursion, no objects kept) and a
document deeper than MAX_YAML_DEPTH or with more than MAX_YAML_NODES nodes is refused, naming where
it came from and the bound; only then is it loaded.
"""

from __future__ import annotations

from typing import Any

import yaml

# The bundled task files nest 6 deep (robots.<name>.base_poses[k].xyz) and hold under 2 000 nodes;
# a request argument 2. The composer overflowed at 30 000 levels (SIGSEGV, 2026-12-24) and loads
# 1 000 in 9 ms: 64 leaves ten times the room real files use. The walk costs 1.0 ms per bundled task
# file, whose load takes 2.3 ms.
MAX_YAML_DEPTH = 64
MAX_YAML_NODES = 1_000_000

# libyaml's parser where PyYAML has it: the same documents, 0.005 s instead of 0.04 s for a task file.
LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)

_OPEN = (yaml.MappingStartEvent, yaml.SequenceStartEvent)
_CLOSE = (yaml.MappingEndEvent, yaml.SequenceEndEvent)
_NODE = (yaml.ScalarEvent, yaml.AliasEvent, yaml.MappingStartEvent, yaml.SequenceStartEvent)


class YamlBoundError(ValueError):
    """A YAML document over the depth or size bound; the message names where it came from."""


def check_yaml_bounds(text: str, where: str, max_depth: int = MAX_YAML_DEPTH,
                      max_nodes: int = MAX_YAML_NODES) -> None:
    """Refuse (YamlBoundError) a document nested deeper than max_depth or with more than max_nodes
    nodes. Syntax errors are left to the loader, which reports them with their line."""
    depth = nodes = 0
    try:
        for event in yaml.parse(text, Loader=LOADER):
            if isinstance(event, _NODE):
                nodes += 1
                if nodes > max_nodes:
                    raise YamlBoundError(f"{where}: more than {max_nodes} YAML nodes (the bound is {max_nodes})")
            if isinstance(event, _OPEN):
                depth += 1
                if depth > max_depth:
                    line = event.start_mark.line + 1 if event.start_mark is not None else "?"
                    raise YamlBoundError(f"{where}: YAML nested more than {max_depth} levels deep (line {line}; "
                                         f"the bound is {max_depth})")
            elif isinstance(event, _CLOSE):
                depth -= 1
    except yaml.YAMLError:
        return


def load_yaml(text: str, where: str) -> Any:
    """The document, once check_yaml_bounds passed; yaml.YAMLError for bad syntax."""
    check_yaml_bounds(text, where)
    return yaml.load(text, Loader=LOADER)
