"""Launching: the command line (cli: the parser; commands: what each command does), the
processes (runner, up, supervisor, router) and the bus recorder and replayer."""
