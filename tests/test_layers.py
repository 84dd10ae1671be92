"""The house's layers, held by the import graph (grimp reads every import, those inside functions
too): no module imports one of a higher layer, the modules of one layer do not import each
other, and no two of srg's modules import each other however indirectly."""

import grimp

# Top to bottom. A layer's modules may import any module of a lower layer, none of a higher
# one, and none of their own layer. Modules left out (the packages of the world and the
# policy, the configs) are held only by the no-circle test below.
LAYERS = [
    grimp.Layer("__main__"),
    grimp.Layer("cli"),
    grimp.Layer("pipeline", "bench_train"),  # what the commands drive
    grimp.Layer("bench"),
    grimp.Layer("report.table1", "report.crosssim"),  # the two reports
    grimp.Layer("claims", "report.paper", "report.plots", "report.render"),
    grimp.Layer("report.agreement", "report.table"),  # the table model: all that claims read
    grimp.Layer("eval", "crosssim", "exposure_strip", "perception.evaluate"),  # what runs simulations for a result
    grimp.Layer("cluster"),  # the sweep's Ray backend
    grimp.Layer("recording"),
    grimp.Layer("rollout"),  # the one rollout: eval, cluster and recording all run episodes through it
    grimp.Layer("train", "env"),
    grimp.Layer("recordings"),  # which demo recording a model learnt from
    grimp.Layer("context"),  # the run context every command builds once: preset, layout, device, split
    grimp.Layer("presets", "store"),
    grimp.Layer("undefined", "files", "registry", "geometry", "config", "blas"),  # the foundations
]


def graph():
    return grimp.build_graph("srg", include_external_packages=False)


def test_no_module_imports_a_higher_layer_or_its_own():
    illegal = graph().find_illegal_dependencies_for_layers(layers=LAYERS, containers={"srg"})
    assert not illegal, "\n".join(f"{d.importer} imports {d.imported}: "
                                  + "; ".join(" -> ".join(r.chains[0]) if hasattr(r, "chains") else str(r)
                                              for r in d.routes) for d in illegal)


def strongly_connected(g) -> list[list[str]]:
    """The import circles: every set of two or more modules that reach each other (Tarjan)."""
    index, low, stack, on_stack, found, counter = {}, {}, [], set(), [], [0]

    def visit(module):
        index[module] = low[module] = counter[0]
        counter[0] += 1
        stack.append(module)
        on_stack.add(module)
        for other in g.find_modules_directly_imported_by(module):
            if other not in index:
                visit(other)
                low[module] = min(low[module], low[other])
            elif other in on_stack:
                low[module] = min(low[module], index[other])
        if low[module] == index[module]:
            component = []
            while True:
                other = stack.pop()
                on_stack.discard(other)
                component.append(other)
                if other == module:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for module in sorted(g.modules):
        if module not in index:
            visit(module)
    return found


def test_no_import_circle():
    assert strongly_connected(graph()) == []


def test_the_circle_check_finds_a_circle():
    g = grimp.ImportGraph()
    for name in ("pkg", "pkg.a", "pkg.b", "pkg.c"):
        g.add_module(name)
    g.add_import(importer="pkg.a", imported="pkg.b")
    g.add_import(importer="pkg.b", imported="pkg.c")
    g.add_import(importer="pkg.c", imported="pkg.a")
    assert strongly_connected(g) == [["pkg.a", "pkg.b", "pkg.c"]]


def test_no_module_is_over_500_lines():
    from pathlib import Path

    import srg

    sizes = {p.relative_to(Path(srg.__file__).parent.parent): len(p.read_text().splitlines())
             for p in Path(srg.__file__).parent.rglob("*.py")}
    assert {str(p): n for p, n in sizes.items() if n > 500} == {}
