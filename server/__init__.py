"""bidil-drive server: the Socket.IO drive server for the Udacity simulator."""
