"""The program without its window: session, editor, history, live fit, review.

Everything a click does, with no Qt: the window (``contactlab.app``) lays out
widgets and binds them to these models, which report changes through plain
events. Tests drive them headless.
"""
