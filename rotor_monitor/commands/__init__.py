"""The rotor-monitor subcommands; ``rotor_monitor.cli`` dispatches to them."""
