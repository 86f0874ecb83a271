"""servodae.codegen: generated kernels (:mod:`.kernels`), their loading
(:mod:`.loader`) and the compiled loops (:mod:`.runtime`, ``runtime.c``).

The submodules are imported on first use (``servodae.codegen.kernels``
after ``import servodae`` as before), so that loading cached kernels does
not import the generator (SymPy)."""


def __getattr__(name: str):
    import importlib
    import importlib.util

    if name.startswith("_") or importlib.util.find_spec(f"{__name__}.{name}") is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return importlib.import_module(f"{__name__}.{name}")
