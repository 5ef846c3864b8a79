# docker compose up --build    REST API on http://localhost:8000/api/v1, live lab on http://localhost:8080
services:
  lab:
    build: .
    image: hexlab:latest
    init: true                 # reaps the job worker processes' zombies, forwards signals
    ports:
      - "8000:8000"            # REST API
      - "8080:8080"            # live lab (viser)
    volumes:
      - hexlab-data:/data      # job store (jobs.sqlite) and result files
    environment:
      HEXLAB_DATA_DIR: /data
    stop_signal: SIGTERM
    stop_grace_period: 20s     # running job items get a few seconds to finish
    restart: unless-stopped

volumes:
  hexlab-data:
