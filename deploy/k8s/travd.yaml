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
