"""The plugin's dock widgets (magicgui containers), one module each."""
