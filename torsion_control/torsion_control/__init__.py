"""Controller nodes of the torsion bench (one per law), the frequency-response analyzer, and the bag recorder/player."""
