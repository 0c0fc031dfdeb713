"""r2f: Repurposing Ray Frontiers for LLM-free open-vocabulary object navigation.

See ``README.md`` for the two commands that run the demo and the tests, and
``docs``/``DESIGN`` notes in the repository for the architecture.
"""

__version__ = "0.1.0"
