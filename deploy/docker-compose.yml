# docker compose -f deploy/docker-compose.yml up --build
services:
  travd:
    build:
      context: ..
      dockerfile: deploy/Dockerfile
    image: travd:latest
    command: ["--demo"]
    ports:
      - "8080:8080"
      - "50051:50051"
      - "9090:9090"
    volumes:
      - travd-store:/var/lib/travd
      - ./travd.toml:/etc/travd/travd.toml:ro
    stop_signal: SIGTERM
    stop_grace_period: 60s
    healthcheck:
      test: ["CMD", "/usr/local/bin/travd", "--version"]
      interval: 30s
    restart: unless-stopped
volumes:
  travd-store: {}
