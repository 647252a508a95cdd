"""The MCAP flight log: the writer a flight feeds as it goes; the reader, export, replay."""
