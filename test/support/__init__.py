"""What the tests share beyond conftest.py: the DDS setup of a session (``dds``) and the
in-process node harness with its helpers (``node``). Test files import these, never
each other."""
