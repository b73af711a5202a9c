# docker compose -f docker/compose.yaml up --build
# Serves the shipped cnn_dncp_v2 on port 4567 of this machine only (the simulator runs here).
# To serve your own model, put it at ./model.pt and uncomment the two lines below.
services:
  bidil-drive:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: bidil-drive:latest
    ports:
      - "127.0.0.1:4567:4567"
    # command: ["/models/model.pt", "--record", "/recordings/drive"]
    # volumes: ["./model.pt:/models/model.pt:ro", "./recordings:/recordings"]
    restart: unless-stopped
