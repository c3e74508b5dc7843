"""What more than one service shares, all pure: the sonar view (fan), frames and angles
(geometry), latitude and longitude (geodesy), walls as segments (walls), and a run judged from
the simulated truth (evaluation)."""
