"""Print the package's module graph, layer by layer, from its imports (``sb3_slamirl.architecture``).

    python scripts/module_graph.py            # each module and what it imports, by layer
    python scripts/module_graph.py --layers   # the graph between layers only

It ends with the cycles and the imports against the data flow; both lists are empty when the
architecture holds (``tests/test_architecture.py`` checks the same).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from sb3_slamirl.architecture import LAYERS, cycles, import_graph, layer_of, upward_imports


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--layers", action="store_true", help="print the graph between layers only")
    args = parser.parse_args()
    graph = import_graph(Path(__file__).resolve().parent.parent)
    for i, (layer, _) in enumerate(LAYERS):
        members = sorted(m for m in graph if layer_of(m) == i)
        if args.layers:
            below = sorted({LAYERS[layer_of(t)][0] for m in members for t in graph[m] if layer_of(t) != i})
            print(f"{i:2d} {layer:<12} -> {', '.join(below) or '-'}")
            continue
        print(f"[{i}] {layer}")
        for m in members:
            print(f"    {m} -> {', '.join(sorted(graph[m])) or '-'}")
    print(f"cycles: {cycles(graph) or 'none'}")
    print(f"imports against the data flow: {upward_imports(graph) or 'none'}")


if __name__ == "__main__":
    main()
