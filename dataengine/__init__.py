"""tesseract-dataengine: build, stream and inspect RGB-DN robot video datasets."""

__version__ = "0.1.0"


def __getattr__(name):
    # `open_dataset` is dataengine.loader's own function (its signature and docstring intact),
    # imported on first use so that `import dataengine` does not import torch.
    if name == "open_dataset":
        from .loader import open_dataset

        return open_dataset
    raise AttributeError(f"module 'dataengine' has no attribute {name!r}")


__all__ = ["open_dataset", "__version__"]
