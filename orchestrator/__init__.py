"""Co-simulation master, CLI, results, metrics and plots (the CLI's ``rendezvous`` command)."""
