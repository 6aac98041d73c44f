"""tesseract-dataengine: build, stream and inspect RGB-DN robot video datasets."""

__version__ = "0.1.0"


def open_dataset(source, **options):
    """Stream a built dataset as a torch IterableDataset. See dataengine.loader.open_dataset."""
    from .loader import open_dataset as _open

    return _open(source, **options)


__all__ = ["open_dataset", "__version__"]
