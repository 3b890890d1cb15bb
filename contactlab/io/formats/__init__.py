"""Readers and writers of the file formats the field uses, one module per format.

Each format module registers itself in :mod:`.registry` (``import_formats()``,
``export_formats()``), the one list the command line, the dialogs and the
docs read. A reader returns a validated :class:`~contactlab.io.store.ImportBatch`
(nothing is written until everything is checked); a writer builds its files
from a :class:`~contactlab.io.store.Snapshot`. ``common`` and ``matching``
hold the checks and the keypoint matching they share.
"""
