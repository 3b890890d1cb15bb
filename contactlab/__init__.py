"""ContactLab: annotate and review 3D contact between two people.

Layers (see README): ``body`` (posable body models), ``annotate`` (regions,
signatures, undoable edits), ``io`` (project store and file formats), ``fit``
(the optimizer), ``app`` (the PySide6 GUI, the only layer that imports Qt).
"""

__version__ = "0.1.0"
