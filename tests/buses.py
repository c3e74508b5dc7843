"""A bus for tests of a service shell: it keeps what the service publishes, in order."""

from sonarnav.services.shell.runtime import Bus


class RecordingBus(Bus):
    def __init__(self):
        self.published = 0
        self.sent: list[tuple[str, object]] = []

    def publish(self, suffix, msg):
        self.sent.append((suffix, msg))
        self.published += 1
