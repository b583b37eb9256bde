"""The ``aicsm-jax`` console script's pieces, below its entry ``aicsm_jax.cli``.

``parser`` builds the parser from one small function per subcommand, the
``cmd_*`` modules run the subcommands, ``options`` turns parsed flags into the
library's configs, ``signals`` turns Ctrl-C and SIGTERM into exit statuses and
``errors`` holds the one-line refusals. Nothing in the library imports these
modules: the console sits on top, and it alone turns errors into exit codes.
Every module imports only the standard library at its top, so that parsing
and ``--help`` load no JAX.
"""
