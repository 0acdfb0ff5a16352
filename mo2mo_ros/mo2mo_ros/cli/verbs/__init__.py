"""The verbs of `mo2mo`: one module each (registry.Verb), found by registry.discover()."""
