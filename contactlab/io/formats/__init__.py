"""Readers and writers of the file formats the field uses, one module per format.

Each reader returns a validated :class:`~contactlab.io.store.ImportBatch`
(nothing is written until everything is checked); each writer builds the
file's content from a :class:`~contactlab.io.store.Snapshot`.
"""

IMPORT_FORMATS = ("images", "openpose", "coco", "flickrci3d", "flickrci3d-classification", "chi3d")
