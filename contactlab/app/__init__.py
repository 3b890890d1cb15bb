"""ContactLab's PySide6 workspace: the only package that imports Qt.

``views`` hold the widgets that show images and bodies and emit picks;
``controller`` turns picks into undoable commands on the project store;
``main_window`` lays them out.
"""
