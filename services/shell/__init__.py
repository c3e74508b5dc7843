"""What runs every service's shell: the runtime (its loop, mailbox, clock, status and
stopping), typed TOML configuration, the registry of service names, systemd's notify
protocol, and the Zenoh router process."""
