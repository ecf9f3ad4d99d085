# kubectl apply -f deploy/k8s/travd-replicas.yaml
# Stateless travd beside PostgreSQL (yours: managed or an operator's): a
# Deployment of replicas that share one database, so any of them answers
# any request and a lost pod's training job is taken over by another. No
# volume: the store is the database. The URL, with its password, comes
# from the Secret.
apiVersion: v1
kind: Secret
metadata:
  name: travd-store
type: Opaque
stringData:
  url: postgres://travd:REPLACE-password@postgres.travd.svc:5432/travd
---
apiVersion: v1
kind: Service
metadata:
  name: travd-replicas
  labels:
    app: travd-replicas
spec:
  selector:
    app: travd-replicas
  ports:
    - name: http
      port: 8080
    - name: grpc
      port: 50051
      appProtocol: grpc
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: travd-replicas
spec:
  replicas: 2
  selector:
    matchLabels:
      app: travd-replicas
  template:
    metadata:
      labels:
        app: travd-replicas
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9090"
    spec:
      terminationGracePeriodSeconds: 60
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: travd
          image: travd:latest
          args: ["--config", "/etc/travd/travd.toml"]
          env:
            - name: TRAVD_STORE
              valueFrom:
                secretKeyRef:
                  name: travd-store
                  key: url
          ports:
            - name: http
              containerPort: 8080
            - name: grpc
              containerPort: 50051
            - name: ops
              containerPort: 9090
          # On the plaintext ops port, so they work with TLS on as well.
          # Readiness is /readyz: 503 while the store cannot be reached
          # (the pod leaves the Service; reads it serves from memory go on
          # for clients already connected), answered at once from the
          # service's own probe of the store. Liveness is /healthz, which
          # stays 200 through a database outage: restarting pods would not
          # bring the database back.
          readinessProbe:
            httpGet:
              path: /readyz
              port: 9090
            periodSeconds: 2
            timeoutSeconds: 1
            failureThreshold: 1
          livenessProbe:
            httpGet:
              path: /healthz
              port: 9090
            periodSeconds: 10
            failureThreshold: 6
          startupProbe:
            httpGet:
              path: /healthz
              port: 9090
            failureThreshold: 30
            periodSeconds: 2
          resources:
            requests:
              cpu: "1"
              memory: 512Mi
            limits:
              cpu: "2"
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: config
              mountPath: /etc/travd
              readOnly: true
      volumes:
        # The same ConfigMap as travd.yaml's (listen addresses, log format).
        - name: config
          configMap:
            name: travd-config
