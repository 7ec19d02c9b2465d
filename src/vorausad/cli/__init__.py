"""The ``vorausad`` command line: thin commands that wire the library together."""
