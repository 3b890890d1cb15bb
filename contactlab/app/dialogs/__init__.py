"""The window's dialogs: import, export, shortcuts and the keys cheat sheet."""
