# kubectl apply -f deploy/k8s/travd.yaml
# One replica: the embedded store (sled) is single-writer, on its own volume.
apiVersion: v1
kind: ConfigMap
metadata:
  name: travd-config
data:
  travd.toml: |
    http = "0.0.0.0:8080"
    grpc = "0.0.0.0:50051"
    ops = "0.0.0.0:9090"
    log_format = "json"
    # Tokens go in the Secret below, mounted over this file in production.
---
apiVersion: v1
kind: Service
metadata:
  name: travd
  labels:
    app: travd
spec:
  selector:
    app: travd
  ports:
    - name: http
      port: 8080
    - name: grpc
      port: 50051
      appProtocol: grpc
    - name: ops
      port: 9090
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: travd
spec:
  serviceName: travd
  replicas: 1
  selector:
    matchLabels:
      app: travd
  template:
    metadata:
      labels:
        app: travd
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9090"
    spec:
      terminationGracePeriodSeconds: 60
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: travd
          image: travd:latest
          args: ["--config", "/etc/travd/travd.toml"]
          env:
            - name: TRAVD_DATA_DIR
              value: /var/lib/travd/store
          ports:
            - name: http
              containerPort: 8080
            - name: grpc
              containerPort: 50051
            - name: ops
              containerPort: 9090
          # Native gRPC probes against grpc.health.v1. They speak plaintext:
          # with tls_cert/tls_key set, replace both by httpGet /readyz and
          # /healthz on port 9090 (the ops port stays plaintext).
          readinessProbe:
            grpc:
              port: 50051
            periodSeconds: 5
          livenessProbe:
            grpc:
              port: 50051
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
            - name: store
              mountPath: /var/lib/travd
            - name: config
              mountPath: /etc/travd
              readOnly: true
      volumes:
        - name: config
          configMap:
            name: travd-config
  volumeClaimTemplates:
    - metadata:
        name: store
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 10Gi
