"""What every layer shares: errors, named signals, messages, interfaces, the trajectory type."""
